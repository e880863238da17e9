"""The dashboard in a real headless Chromium against a real `irmkg serve` on loopback: the login, every
page without console errors or failed requests, charts drawn from the data in the database, filters in
the URL and in the form, the tries they count, the demonstrations for knowledge engineers, no script injection,
laptop and tablet layouts (screenshots in artifacts/)."""

from __future__ import annotations

import re
from urllib.parse import parse_qs, urlencode, urlsplit

import httpx
import pytest

from tests.browser.conftest import VIEWPORTS, WORK_ORDERS, XSS, Watch, draw, login, screenshot, wait_completed

PAGES = {"outcomes": "/dashboard", "learning": "/dashboard/learning", "graph": "/dashboard/graph"}


def figure_data(page, figure: str) -> list[dict]:
    """The traces plotly drew in a figure's node (name, x, y, customdata)."""
    return page.evaluate("""id => document.getElementById(id).data.map(
        t => ({name: t.name, x: t.x, y: t.y, r: t.r, customdata: t.customdata, type: t.type}))""", f"fig-{figure}")


@pytest.mark.parametrize("viewport", list(VIEWPORTS))
def test_every_page_loads_clean_and_fits_the_screen(browser, dashboard, viewport):
    ctx = browser.new_context(viewport=VIEWPORTS[viewport])
    try:
        page = ctx.new_page()
        watch = Watch(page, dashboard.url)
        login(page, dashboard)
        for name, path in PAGES.items():
            page.goto(dashboard.url + path)
            draw(page)
            assert page.locator(".js-plotly-plot").count() >= 1, name
            overflow = page.evaluate("() => document.documentElement.scrollWidth - window.innerWidth")
            assert overflow <= 1, f"{name} is {overflow}px wider than the {viewport} screen"
            spilled = page.evaluate("""() => [...document.querySelectorAll('dl.evidence dd')]
                .filter(dd => dd.scrollWidth > dd.clientWidth + 1).map(dd => dd.textContent.trim())""")
            assert spilled == [], f"{name}: evidence runs into the next column on the {viewport} screen: {spilled}"
            screenshot(page, f"{name}-{viewport}")
        assert watch.problems == []
    finally:
        ctx.close()


def test_the_login_form_admits_client_keys_only_and_keeps_the_key_out_of_reach_of_scripts(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    page.goto(dashboard.url + "/dashboard?method=rule")
    assert page.url.startswith(dashboard.url + "/dashboard/login?next=")
    for role, status, message in (("worker", 403, "worker key cannot open the dashboard"), (None, 401, "not valid")):
        page.fill("input[name=api_key]", dashboard.keys[role] if role else "irmkg_c_wrong")
        with page.expect_response(lambda r: r.url.endswith("/dashboard/login") and r.request.method == "POST") as answer:
            page.click("button[type=submit]")
        assert answer.value.status == status
        assert message in page.inner_text("[role=alert]") and context.cookies() == []
    watch.problems.clear()  # the two refusals were meant to answer 4xx
    page.fill("input[name=api_key]", dashboard.keys["client"])
    page.click("button[type=submit]")
    page.wait_for_url(dashboard.url + "/dashboard?method=rule")  # back to the view that was asked for
    (cookie,) = context.cookies()
    assert cookie["httpOnly"] and cookie["sameSite"] == "Strict" and cookie["path"] == "/dashboard"
    assert dashboard.keys["client"] not in cookie["value"] and page.evaluate("document.cookie") == ""
    page.click("text=Log out")
    page.wait_for_url(dashboard.url + "/dashboard/login")
    page.goto(dashboard.url + "/dashboard")
    assert page.url.startswith(dashboard.url + "/dashboard/login") and context.cookies() == []
    assert watch.problems == []


def table4_counts(dashboard, **filters) -> tuple[dict, dict]:
    """Table 4 as the API counts it (the first choices): {method: {task category and "Total": [successes,
    total]}}, and the overall tally."""
    cells: dict = {}
    for g in dashboard.api("/v1/outcomes/summary", group_by="task_category,method", alternative=0, **filters)["groups"]:
        cells.setdefault(g["key"]["method"], {})[g["key"]["task_category"]] = [g["success"], g["total"]]
    per_method = dashboard.api("/v1/outcomes/summary", group_by="method", alternative=0, **filters)
    for g in per_method["groups"]:
        cells[g["key"]["method"]]["Total"] = [g["success"], g["total"]]
    return cells, per_method["overall"]


def test_the_table4_chart_holds_the_counts_in_the_database(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    draw(page)
    expected, overall = table4_counts(dashboard)
    drawn = {t["name"]: dict(zip(t["x"], t["customdata"], strict=True)) for t in figure_data(page, "table4")}
    assert drawn == expected and set(drawn) == {"irmkg", "rule", "explicit"}
    for t in figure_data(page, "table4"):  # bar heights are the rates of those counts
        assert t["y"] == [round(100 * s / n, 1) for s, n in t["customdata"]]
    assert page.locator("#fig-table4 .bars .point").count() == sum(len(v) for v in expected.values())
    assert page.inner_text("#stat-success").startswith(f"{overall['success'] / overall['total']:.3f}")
    assert watch.problems == []


def test_a_filter_chosen_in_the_form_goes_into_the_url_and_changes_every_chart(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    draw(page)
    page.select_option("select[name=method]", "rule")
    page.select_option("select[name=object_class]", "Saw")
    page.click("text=Apply")
    page.wait_for_url("**/dashboard?method=rule&object_class=Saw")  # empty fields stay out of a shared URL
    draw(page)
    saw = dashboard.api("/v1/outcomes/summary", group_by="task_category", method="rule", object_class="Saw")
    drawn = figure_data(page, "table4")
    assert [t["name"] for t in drawn] == ["rule"]
    assert dict(zip(drawn[0]["x"], drawn[0]["customdata"], strict=True)) == {
        **{g["key"]["task_category"]: [g["success"], g["total"]] for g in saw["groups"]},
        "Total": [saw["overall"]["success"], saw["overall"]["total"]]}
    assert [t["name"] for t in figure_data(page, "timeline")] == ["rule"]
    reasons = {r for t in figure_data(page, "failures") for r in t["y"]}
    assert reasons == {"slip", "damage"}  # the failure reasons (only the vocabulary's): the injected message never ran
    assert page.locator("#jobs tbody tr").count() == 3 and page.locator("#jobs").inner_text().count("Grasp_Cross_Saw") == 3
    shared = page.url
    other = context.browser.new_context(viewport=VIEWPORTS["tablet"])  # someone the link was sent to
    try:
        theirs = other.new_page()
        login(theirs, dashboard, path=shared[len(dashboard.url):])
        assert theirs.url == shared
        draw(theirs)
        assert figure_data(theirs, "table4") == drawn
    finally:
        other.close()
    page.goto(dashboard.url + "/dashboard?since=2999-01-01")
    assert page.locator("#panel-table4 .empty").inner_text() == "No outcomes match the filters yet."
    assert page.locator(".js-plotly-plot").count() == 0
    assert watch.problems == []


def test_the_injected_text_stays_text(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    draw(page)
    assert XSS in page.locator("#jobs").inner_text() and f"tag {XSS}" in page.locator("#jobs .tag").all_inner_texts()
    assert XSS in page.eval_on_selector_all("#tag-options option", "os => os.map(o => o.value)")
    figures = page.locator("script[data-figure]").count()
    assert page.locator("script").count() == figures + 2  # plotly.js and the dashboard's script, nothing injected
    page.fill("input[name=tag]", XSS)  # the tag as a filter: in the form, the URL, the links and the command
    page.click("text=Apply")
    page.wait_for_url(lambda url: parse_qs(urlsplit(url).query) == {"tag": [XSS]})
    draw(page)
    assert page.input_value("input[name=tag]") == XSS and page.locator(".notes").count() == 0
    assert {t["name"]: dict(zip(t["x"], t["customdata"], strict=True)) for t in figure_data(page, "table4")} == {
        "rule": {"Grasp": [0, 1], "Total": [0, 1]}}  # only the job with that tag
    assert page.locator("script").count() == page.locator("script[data-figure]").count() + 2
    assert urlencode({"tag": XSS}) in page.inner_text("#export-command")
    assert page.get_attribute("nav >> text=Learning", "href") == "/dashboard/learning?" + urlencode({"tag": XSS})
    assert watch.problems == []


def test_a_tag_typed_into_the_form_goes_into_the_url_and_the_charts_show_that_work_orders_success(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    draw(page)
    everything = figure_data(page, "table4")
    assert page.eval_on_selector_all("#tag-options option", "os => os.map(o => o.value)") == sorted([*WORK_ORDERS, XSS])
    for tag in WORK_ORDERS:
        page.fill("input[name=tag]", tag)
        page.click("text=Apply")
        page.wait_for_url(f"**/dashboard?{urlencode({'tag': tag})}")  # as the server writes its links: WO+47%2F12
        draw(page)
        expected, overall = table4_counts(dashboard, tag=tag)
        drawn = figure_data(page, "table4")
        assert {t["name"]: dict(zip(t["x"], t["customdata"], strict=True)) for t in drawn} == expected == (
            {"rule": {"Grasp": [1, 2], "Total": [1, 2]}} if tag == "WO-4711" else {"rule": {"Rotate": [1, 1], "Total": [1, 1]}})
        assert drawn != everything
        assert page.inner_text("#stat-success").startswith(f"{overall['success'] / overall['total']:.3f}")
        jobs = dashboard.api("/v1/jobs", tag=tag)
        assert page.locator("#jobs tbody tr").count() == jobs["total"] == overall["total"]
        assert page.input_value("input[name=tag]") == tag and page.locator(".notes").count() == 0
    page.click("nav >> text=Graph & embeddings")  # the graph has no tags: the page says so and keeps it for the way back
    page.wait_for_url(f"**/dashboard/graph?{urlencode({'tag': WORK_ORDERS[1]})}")
    assert f"tag '{WORK_ORDERS[1]}': not used on this page" in page.inner_text(".notes")
    page.click("text=clear filters")
    page.wait_for_url("**/dashboard/graph?view=entities")
    assert page.input_value("input[name=tag]") == ""
    assert watch.problems == []


def test_the_embeddings_are_drawn_in_polar_coordinates_for_the_chosen_object_class(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard, path="/dashboard/graph")
    draw(page)
    assert page.locator("#fig-fig3-object .polarlayer .trace").count() >= 2
    saw = figure_data(page, "fig3-object")
    assert saw[0]["name"].startswith("Saw ") and len(saw[1]["r"]) == 2  # Saw and its two instances
    page.select_option("select[name=object_class]", "Plier")
    page.click("text=Apply")
    page.wait_for_url("**/dashboard/graph?object_class=Plier&view=entities")
    draw(page)
    assert figure_data(page, "fig3-object")[0]["name"].startswith("Plier ")
    page.click("text=one point per embedding dimension")
    page.wait_for_url("**/dashboard/graph?object_class=Plier&view=dimensions")
    draw(page)
    dims = figure_data(page, "fig3-object")
    assert dims[0]["name"].startswith("Plier ") and len(dims[0]["r"]) == 16  # IRMKG_DIM of the test service
    entities = {t["x"][i]: t["y"][i] for t in figure_data(page, "entities")[:1] for i in range(len(t["x"]))}
    assert entities["Object_Class"] == page.evaluate("""() => +[...document.querySelectorAll('#entities tr')]
        .find(r => r.cells[0].innerText === 'Object_Class').cells[2].innerText""")
    assert watch.problems == []


def test_the_failure_reason_and_model_version_filters_go_through_the_form_and_unknown_values_are_noted(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    draw(page)
    versions = page.eval_on_selector("select[name=model_version]", "s => [...s.options].map(o => o.textContent)")
    assert versions[0] == "all" and "v1" in versions  # the tiny model the irmkg jobs were answered by
    page.select_option("select[name=failure_reason]", "slip")
    page.click("text=Apply")
    page.wait_for_url("**/dashboard?failure_reason=slip")
    draw(page)
    slips = dashboard.api("/v1/outcomes/summary", group_by="task_category,method", failure_reason="slip")
    expected: dict = {}
    for g in slips["groups"]:
        expected.setdefault(g["key"]["method"], {})[g["key"]["task_category"]] = [g["success"], g["total"]]
    drawn = {t["name"]: dict(zip(t["x"], t["customdata"], strict=True)) for t in figure_data(page, "table4")}
    assert {m: {k: v for k, v in cells.items() if k != "Total"} for m, cells in drawn.items()} == expected
    assert {r for t in figure_data(page, "failures") for r in t["y"]} == {"slip"}
    assert page.locator(".notes").count() == 0
    page.goto(dashboard.url + "/dashboard?object_class=Nope&model_version=latest")
    notes = page.inner_text(".notes")
    assert "object_class: 'Nope' is not an object class the graph or the job history knows; nothing matches" in notes
    assert "model_version: 'latest' is not a model version" in notes
    assert page.eval_on_selector("select[name=object_class]", "s => s.selectedOptions[0].textContent") == "Nope (unknown)"
    assert page.locator("#panel-table4 .empty").inner_text() == "No outcomes match the filters yet."
    assert watch.problems == []


def test_the_tries_filter_switches_every_success_rate_between_first_choices_and_every_try(context, dashboard):
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    draw(page)

    def tallies(**query) -> tuple[list[int], dict[str, list[int]]]:
        """Table 4's irmkg total and the versions chart's irmkg bars as the API counts them."""
        total = dashboard.api("/v1/outcomes/summary", group_by="method", method="irmkg", **query)["overall"]
        versions = dashboard.api("/v1/outcomes/summary", group_by="model_version", method="irmkg", **query)["groups"]
        return [total["success"], total["total"]], {f"v{g['key']['model_version']}": [g["success"], g["total"]] for g in versions}

    def drawn(figure: str) -> dict[str, list[int]]:
        [irmkg] = [t for t in figure_data(page, figure) if t["name"] == "irmkg"]
        return dict(zip(irmkg["x"], irmkg["customdata"], strict=True))

    assert page.eval_on_selector("select[name=tries]", "s => s.selectedOptions[0].textContent") == "first choices"
    for tries, query in (("first choices", {"alternative": 0}), ("every try", {})):
        total, versions = tallies(**query)
        assert drawn("table4")["Total"] == total and drawn("versions") == versions, tries
        timeline = [c for t in figure_data(page, "timeline") if t["name"] == "irmkg" for c in t["customdata"]]
        assert [sum(c[0] for c in timeline), sum(c[1] for c in timeline)] == total, tries
        labels = page.locator("#panel-table4 .counts, #panel-timeline .counts, #panel-versions .counts, "
                              "#panel-confidence .counts, #panel-failures .counts").all_inner_texts()
        assert len(labels) == 5 and all(t.startswith(f"counts {'the first choices' if query else 'every try'}") for t in labels)
        assert tries in page.inner_text("#stat-success")
        if query:
            page.select_option("select[name=tries]", "every")
            page.click("text=Apply")
            page.wait_for_url("**/dashboard?tries=every")
            draw(page)
    every, first = tallies(), tallies(alternative=0)
    assert every[0][1] == first[0][1] + 1  # the chain's retry is the one more try
    export = page.inner_text("#export-command")
    assert "alternative=0" not in export and export.startswith(f"curl -s '127.0.0.1:{dashboard.service.port}/v1/outcomes/export")
    page.click("nav >> text=Learning")  # the navigation keeps the view: back on the outcomes page, every try again
    page.wait_for_url("**/dashboard/learning?tries=every")
    page.click("nav >> text=Outcomes")
    page.wait_for_url("**/dashboard?tries=every")
    assert page.eval_on_selector("select[name=tries]", "s => s.selectedOptions[0].textContent") == "every try"
    assert watch.problems == []


def test_the_demonstrations_view_is_the_apis_upload_with_the_try_each_job_was_for_admin_keys(context, dashboard):
    context.grant_permissions(["clipboard-read", "clipboard-write"], origin=dashboard.url)
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard)
    assert page.locator("nav >> text=Demonstrations").count() == 0  # a client key's navigation
    with page.expect_response(lambda r: r.url.endswith("/dashboard/demonstrations")) as answer:
        page.goto(dashboard.url + "/dashboard/demonstrations")
    assert answer.value.status == 403 and "use an admin key" in page.inner_text("[role=alert]")
    watch.problems.clear()  # the refusal was meant to answer 403
    page.fill("input[name=api_key]", dashboard.keys["admin"])  # the form it shows: sign in as a knowledge engineer
    page.click("button[type=submit]")
    page.wait_for_url(dashboard.url + "/dashboard/demonstrations")
    assert page.locator("nav a[aria-current=page]").inner_text() == "Demonstrations"

    want = dashboard.api("/v1/demonstrations", role="admin")
    assert page.locator("#demonstrations tbody tr").count() == len(want["demonstrations"]) >= 1
    assert page.inner_text("#stat-triples b") == str(len(want["triples"]))
    [demo] = [d for d in want["demonstrations"] if d["task_instance"] == "Lift_Stepper_Motor_NEMA34"]
    assert demo["jobs"] == [dashboard.chain[1]]  # the alternative that lifted it, not the first choice that slipped
    row = page.locator('#demonstrations tr[data-task="Lift_Stepper_Motor_NEMA34"]')
    assert f"job {dashboard.chain[1]}: alternative 1, retrying job {dashboard.chain[0]}" in row.inner_text()
    assert demo["gripper"] in row.inner_text() and demo["component"] in row.inner_text()
    row.locator("summary").click()  # its new triples, folded until asked for
    assert row.locator("ul.triples li").count() == demo["new_triples"]

    command = page.inner_text("#fetch-command")
    url = re.match(r"curl -s '([^']+)' -H \"Authorization: Bearer \$ADMIN\" > demonstrations.tsv$", command).group(1)
    fetched = httpx.get("http://" + url, headers={"Authorization": f"Bearer {dashboard.keys['admin']}"}, timeout=30)
    assert fetched.status_code == 200 and "# Lift_Stepper_Motor_NEMA34:" in fetched.text
    assert fetched.text.count("\n") == 1 + len(want["demonstrations"]) + len(want["triples"])  # header, comments, triples
    page.click("button[data-copy=fetch-command]")
    page.wait_for_function("() => document.querySelector('button[data-copy=fetch-command]').textContent === 'Copied'")
    assert page.evaluate("navigator.clipboard.readText()") == command

    page.select_option("select[name=tries]", "every")  # every try counts here anyway: the page says so
    page.select_option("select[name=task_category]", "Lift")
    page.click("text=Apply")
    page.wait_for_url("**/dashboard/demonstrations?task_category=Lift&tries=every")
    assert "tries 'every': not used on this page" in page.inner_text(".notes")
    lifts = dashboard.api("/v1/demonstrations", role="admin", task_category="Lift")["demonstrations"]
    assert page.locator("#demonstrations tbody tr").count() == len(lifts) and "task_category=Lift" in page.inner_text("#fetch-command")
    for name, size in VIEWPORTS.items():
        page.set_viewport_size(size)
        overflow = page.evaluate("() => document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 1, f"the demonstrations are {overflow}px wider than the {name} screen"
        screenshot(page, f"demonstrations-{name}")
    page.goto(dashboard.url + "/dashboard/demonstrations?since=2999-01-01")
    assert page.locator("#panel-demonstrations .empty").count() == 1 and page.locator("#panel-held .empty").count() == 1
    assert watch.problems == []


M8_SCREW = {"task": "Screw", "object": {"class": "Machine_Screw", "name": "M8_Screw", "components": [
    {"category": "Head", "material": "Metal", "component_class": "Screw_Head"},
    {"category": "Body", "material": "Metal", "component_class": "Threaded_Shank"}]}}


def test_a_held_job_released_on_the_review_panel_with_another_force_runs_in_the_simulated_cell(context, dashboard):
    """The README's M8 screw: the model gives it Weak (3 Nm) at a coin flip against Medium; a person picks
    Strong on the panel, and MuJoCo seats the screw. A second held job is cancelled on the panel."""
    client = {"Authorization": f"Bearer {dashboard.keys['client']}"}
    held = [httpx.post(dashboard.url + "/v1/jobs", headers=client, timeout=60, json={
        **M8_SCREW, "method": "irmkg", "review_below": 1, "tag": "WO-REVIEW"}).json() for _ in range(2)]
    assert [j["state"] for j in held] == ["held", "held"], held
    page = context.new_page()
    watch = Watch(page, dashboard.url)
    login(page, dashboard, path="/dashboard?tag=WO-REVIEW")
    release = page.locator(f'form[aria-label="release job {held[0]["id"]}"]')
    assert release.locator("select[name=force]").input_value() == held[0]["parameters"]["force"]  # the model's
    release.locator("select[name=force]").select_option("Strong")
    release.locator("button[type=submit]").click()
    page.wait_for_url(f"**/dashboard?tag=WO-REVIEW&reviewed={held[0]['id']}")
    notice = page.inner_text("#review-notice")
    assert notice.startswith(f"Job {held[0]['id']} (Screw_M8_Screw) was released by ") and "Strong (8 Nm)" in notice
    assert f"replacing the model's Electric_Screwdriver, {held[0]['parameters']['force']}" in notice
    page.locator(f'form[aria-label="cancel job {held[1]["id"]}"] button').click()
    page.wait_for_url(f"**/dashboard?tag=WO-REVIEW&reviewed={held[1]['id']}")
    assert "is cancelled: it will not run" in page.inner_text("#review-notice")
    assert page.locator("#panel-review").count() == 0  # nothing of the work order waits any more
    assert watch.problems == []
    wait_completed(httpx.Client(base_url=dashboard.url, timeout=60), client, [held[0]["id"]])
    job = dashboard.api(f"/v1/jobs/{held[0]['id']}")
    assert (job["method"], job["parameters"]["force"], job["outcome"]["success"]) == ("explicit", "Strong", True), job
    assert dashboard.api(f"/v1/jobs/{held[1]['id']}")["state"] == "cancelled"

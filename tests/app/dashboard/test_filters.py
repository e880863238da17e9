"""Dashboard filters round-trip through the URL query; bad values are dropped with a note."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from urllib.parse import parse_qsl

from app.dashboard.filters import API_FILTERS, DashboardFilter


def test_a_filter_parses_from_the_query_and_writes_the_same_view_back():
    f = DashboardFilter.parse({"since": "2026-03-01T08:30", "until": "2026-03-02", "method": "rule",
                               "task_category": "Grasp", "object_class": "Saw"})
    assert f.since == datetime(2026, 3, 1, 8, 30, tzinfo=UTC)
    assert f.until == datetime(2026, 3, 3, tzinfo=UTC)  # a date as `until` includes that whole day
    assert (f.method, f.task_category, f.object_class, f.problems) == ("rule", "Grasp", "Saw", ())
    again = DashboardFilter.parse(dict(parse_qsl(f.query()[1:])))
    assert again == f
    o = f.outcomes(success=False)
    assert (o.method, o.task_category, o.object_class, o.since, o.until, o.success) == \
        ("rule", "Grasp", "Saw", f.since, f.until, False)


def test_empty_fields_mean_no_filter_and_an_empty_query():
    f = DashboardFilter.parse({"since": "", "method": "", "object_class": "  "})
    assert f == DashboardFilter() and f.query() == "" and not f.active


def test_times_with_offsets_are_taken_to_utc():
    f = DashboardFilter.parse({"since": "2026-03-01T10:00+02:00", "until": "2026-03-01T09:00Z"})
    assert f.since == datetime(2026, 3, 1, 8, tzinfo=UTC) and f.until == datetime(2026, 3, 1, 9, tzinfo=UTC)


def test_values_that_do_not_parse_are_dropped_with_a_note_each():
    f = DashboardFilter.parse({"since": "soon", "method": "magic", "task_category": "<script>", "object_class": "Saw"})
    assert (f.since, f.method, f.task_category, f.object_class) == (None, None, None, "Saw")
    assert len(f.problems) == 3 and "since: 'soon'" in f.problems[0]
    f = DashboardFilter.parse({"since": "2026-03-02", "until": "2026-03-01"})
    assert (f.since, f.until) == (None, None) and "until is not after since" in f.problems[0]


def test_a_preset_keeps_the_other_filters_and_starts_a_span_before_now():
    now = datetime(2026, 3, 1, 12, 0, 42, tzinfo=UTC)
    f = DashboardFilter.parse({"until": "2026-01-01", "method": "irmkg"}).last(timedelta(days=7), now)
    assert f.query() == "?since=2026-02-22T12%3A00&method=irmkg"


def test_changes_apply_to_a_link_without_changing_the_filter():
    f = DashboardFilter(method="rule")
    assert f.query(view="dimensions") == "?method=rule&view=dimensions"
    assert f.query(method=None) == "" and f.method == "rule"


def test_model_version_and_failure_reason_round_trip_and_reach_the_outcome_service():
    f = DashboardFilter.parse({"model_version": "v3", "failure_reason": "slip", "method": "irmkg"})
    assert (f.model_version, f.failure_reason, f.problems) == (3, "slip", ())
    assert f.query() == "?method=irmkg&model_version=3&failure_reason=slip"
    assert DashboardFilter.parse(dict(parse_qsl(f.query()[1:]))) == f
    o = f.outcomes()
    assert (o.model_version, o.failure_reason, o.method) == (3, "slip", "irmkg")
    assert f.cleared(view="dimensions") == "?view=dimensions"


def test_the_task_instance_round_trips_and_reaches_the_outcome_service():
    f = DashboardFilter.parse({"task_instance": " Lift_Plier_1 ", "method": "rule"})
    assert (f.task_instance, f.problems) == ("Lift_Plier_1", ())
    assert f.query() == "?method=rule&task_instance=Lift_Plier_1"
    assert DashboardFilter.parse(dict(parse_qsl(f.query()[1:]))) == f
    assert f.outcomes().task_instance == "Lift_Plier_1" and f.cleared() == ""
    bad = DashboardFilter.parse({"task_instance": "Lift Plier<1>"})
    assert bad.task_instance is None and bad.problems == ("task_instance: 'Lift Plier<1>' is not a name; ignored",)


def test_a_model_version_that_is_not_a_positive_number_is_dropped_with_a_note():
    for raw in ("0", "-1", "latest", "v"):
        f = DashboardFilter.parse({"model_version": raw})
        assert f.model_version is None and f.problems == (
            f"model_version: {raw!r} is not a model version (1, 2, … or v1, v2, …); ignored",)


def test_the_tries_round_trip_with_the_first_choices_left_out_of_links_and_reach_the_outcome_service():
    assert DashboardFilter().tries == "first" and DashboardFilter().outcomes().alternative == 0
    f = DashboardFilter.parse({"tries": "every", "method": "irmkg"})
    assert (f.tries, f.outcomes().alternative, f.active) == ("every", None, True)
    assert f.query() == "?method=irmkg&tries=every" and DashboardFilter.parse(dict(parse_qsl(f.query()[1:]))) == f
    assert DashboardFilter.parse({"tries": "first"}).query() == "" and f.outcomes(alternative=2).alternative == 2
    odd = DashboardFilter.parse({"tries": "some"})
    assert odd.tries == "first" and "tries: 'some' is not one of first, every" in odd.problems[0]


def test_an_api_query_names_the_filter_as_the_route_does():
    f = DashboardFilter.parse({"since": "2026-03-01T08:30", "method": "irmkg", "failure_reason": "slip"})
    export = ("since", "method", "failure_reason", "alternative")
    assert dict(parse_qsl(f.api_query(export)[1:])) == {"since": "2026-03-01T08:30:00+00:00", "method": "irmkg",
                                                        "failure_reason": "slip", "alternative": "0"}
    assert f.api_query(("method",), format="tsv") == "?method=irmkg&format=tsv"  # what the route does not take stays out
    assert DashboardFilter(tries="every").api_query(export) == ""


def test_a_tag_is_free_text_as_a_job_takes_it_and_round_trips_url_encoded():
    f = DashboardFilter.parse({"tag": "  line 3/WO 47.11 & co  ", "method": "rule"})
    assert (f.tag, f.problems) == ("line 3/WO 47.11 & co", ())  # spaces, dots, slashes: not a name, still a tag
    assert f.query() == "?method=rule&tag=line+3%2FWO+47.11+%26+co"
    assert DashboardFilter.parse(dict(parse_qsl(f.query()[1:]))) == f
    assert f.form()["tag"] == "line 3/WO 47.11 & co" and f.outcomes().tag == "line 3/WO 47.11 & co"
    assert f.cleared() == "" and DashboardFilter.parse({"tag": "WO-4711"}).query(tag=None) == ""
    longest = "W" * 200
    assert DashboardFilter.parse({"tag": longest}).tag == longest


def test_a_tag_with_control_characters_or_longer_than_a_jobs_is_dropped_with_a_note():
    for raw in ("WO\x00-4711", "WO-4711\nSet-Cookie: x", "WO\x7f1", "W\x85O"):
        f = DashboardFilter.parse({"tag": raw, "method": "rule"})
        assert (f.tag, f.method) == (None, "rule") and f.problems == (
            f"tag: {raw!r} holds a control character (a newline, a tab, …), so no job has it; ignored",)
    f = DashboardFilter.parse({"tag": "W" * 201})
    assert f.tag is None and f.problems == (f"tag: {'W' * 40!r}… is longer than 200 characters, so no job has it; ignored",)


def test_an_unknown_tag_matches_nothing_and_a_page_that_does_not_use_the_tag_says_so():
    f = DashboardFilter.parse({"tag": "WO-9999"})
    known = {"tag": ["WO-4711"]}
    assert f.notes(known, "/dashboard") == ["tag: 'WO-9999' is not a tag of any job the graph or the job history knows; "
                                            "nothing matches"]
    assert DashboardFilter.parse({"tag": "WO-4711"}).notes(known, "/dashboard") == []
    assert DashboardFilter.parse({"tag": "WO-4711"}).notes(known, "/dashboard/demonstrations") == []
    for path in ("/dashboard/learning", "/dashboard/graph"):  # learning sessions and the graph have no tags
        assert DashboardFilter.parse({"tag": "WO-4711"}).notes(known, path) == [
            "tag 'WO-4711': not used on this page; the outcomes page applies it"]


def test_the_tag_goes_into_the_query_of_both_api_routes_that_take_one():
    f = DashboardFilter.parse({"tag": "WO 47/11", "task_category": "Grasp"})
    assert f.api_query(API_FILTERS["/v1/outcomes/export"]) == "?task_category=Grasp&tag=WO+47%2F11&alternative=0"
    assert f.api_query(API_FILTERS["/v1/demonstrations"], format="tsv") == "?task_category=Grasp&tag=WO+47%2F11&format=tsv"
    assert "'" not in DashboardFilter(tag="WO'1; rm -rf /").api_query(("tag",))  # stays inside the curl's quotes

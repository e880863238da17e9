"""The dashboard: HTML pages over the outcome history, learning sessions and the graph, for engineers and
managers, and the demonstrations the outcomes would teach the graph, for knowledge engineers. Filters live in
the URL query. The pages read; the one thing a person does on them is decide on the jobs held for review
(release, as planned or with other parameters, or cancel), as POST /v1/jobs/{id}/release and /cancel do with
a client key. Admin actions stay in the API.

Pages need a client or admin key: given once on /dashboard/login, then held as a signed session cookie
(see app.dashboard.auth). Without one a page redirects to the login form; a worker key is refused (403), and so
is a client key on the demonstrations page (an admin key's, as GET /v1/demonstrations)."""

from __future__ import annotations

from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated
from urllib.parse import parse_qs, parse_qsl, quote, urlencode, urlsplit

import plotly
from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool

from app.api.deps import DbDep, MaybeModelDep, SchemaDep
from app.api.problems import STATUS
from app.dashboard import auth, pages
from app.dashboard.filters import PRESETS, DashboardFilter
from app.dashboard.queries import filter_options
from app.dashboard.render import STATIC, render
from app.errors import IrmkgError
from app.jobs import service as jobs_service
from app.kg.semantics import Parameters

PREFIX = "/dashboard"
# plotly.js ships inside the plotly package: served from here, nothing is fetched from elsewhere.
ASSETS = {"plotly.min.js": Path(plotly.__file__).with_name("package_data") / "plotly.min.js",
          **{name: STATIC / name for name in ("dashboard.js", "dashboard.css", "favicon.svg")}}
MEDIA = {".js": "text/javascript", ".css": "text/css", ".svg": "image/svg+xml"}
# Plotly sets inline styles on the nodes it draws; scripts run only from files this service serves.
CSP = ("default-src 'none'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; "
       "font-src 'self'; connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'")
PAGE_HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff", "Referrer-Policy": "same-origin",
                "X-Frame-Options": "DENY", "Cache-Control": "no-store"}


class DashboardRoute(APIRoute):
    """Answers a page's auth failures with HTML (a redirect to the login form, or 403) instead of
    problem+json, and gives every dashboard response its security headers."""

    def get_route_handler(self) -> Callable:
        handler = super().get_route_handler()

        async def run(request: Request) -> Response:
            try:
                response = await handler(request)
            except auth.LoginRequired:
                back = _here(request) if request.method == "GET" else PREFIX  # a form's action is no page to return to
                response = RedirectResponse(f"{PREFIX}/login?next={quote(back, safe='')}", status_code=303)
                if auth.COOKIE in request.cookies:
                    response.delete_cookie(auth.COOKIE, path=PREFIX)
            except auth.NotAllowed as exc:
                response = HTMLResponse(render("login.html", error=str(exc), next=_here(request), viewer=None), 403)
            for name, value in PAGE_HEADERS.items():
                response.headers.setdefault(name, value)
            return response

        return run


router = APIRouter(prefix=PREFIX, include_in_schema=False, route_class=DashboardRoute)


def _here(request: Request) -> str:
    return request.url.path + (f"?{request.url.query}" if request.url.query else "")


def _safe_next(target: str | None) -> str:
    """Only a dashboard path of this service (never another host: no open redirect)."""
    target = target or ""
    parts = urlsplit(target)
    if parts.scheme or parts.netloc or not parts.path.startswith(PREFIX) or "\\" in target:
        return PREFIX
    return target


def viewer(request: Request) -> auth.Viewer:
    state = request.app.state
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return auth.by_key(state.db, state.secret, header[7:])
    cookie = request.cookies.get(auth.COOKIE)
    if not cookie:
        raise auth.LoginRequired("log in with a client or admin API key")
    return auth.by_cookie(state.db, state.secret, cookie)


ViewerDep = Annotated[auth.Viewer, Depends(viewer)]


def knowledge_engineer(me: ViewerDep) -> auth.Viewer:
    """An admin key: GET /v1/demonstrations, whose answer the demonstrations page shows, takes one."""
    if not auth.may(me, "admin"):
        raise auth.NotAllowed(me.role, "the demonstrations", "an admin key, as GET /v1/demonstrations does")
    return me


EngineerDep = Annotated[auth.Viewer, Depends(knowledge_engineer)]
# The pages in the navigation with the role each needs.
NAV = ((PREFIX, "Outcomes", "client"), (f"{PREFIX}/learning", "Learning", "client"),
       (f"{PREFIX}/graph", "Graph & embeddings", "client"), (f"{PREFIX}/demonstrations", "Demonstrations", "admin"))


def _api(request: Request) -> str:
    """The service as a command line names it: host:port over http (curl's default), the full origin otherwise."""
    url = request.url
    return url.netloc if url.scheme == "http" else f"{url.scheme}://{url.netloc}"


def _page(template: str, request: Request, db, f: DashboardFilter, viewer: auth.Viewer, body: dict, *,
          keep: dict | None = None, status: int = 200) -> HTMLResponse:
    """Render a page with the filter form; `keep`: the page's own query values, kept when filters change."""
    now = datetime.now(UTC)
    keep = keep or {}
    presets = {label: f.last(span, now).query(**keep) for label, span in PRESETS.items()}
    nav = [(href, label) for href, label, role in NAV if auth.may(viewer, role)]
    cookie = request.cookies.get(auth.COOKIE)
    csrf = auth.form_token(request.app.state.secret, cookie) if cookie else ""
    return HTMLResponse(render(template, f=f, options=filter_options(db, f), presets=presets, viewer=viewer, nav=nav,
                               path=request.url.path, keep=keep, api=_api(request), csrf=csrf, here=_here(request),
                               **body), status_code=status)


@router.get("", response_class=HTMLResponse)
def outcomes(request: Request, db: DbDep, schema: SchemaDep, me: ViewerDep):
    """Success by task category × method (Table 4, live), over time, by model version; failure reasons;
    recent jobs with their evidence."""
    f = DashboardFilter.parse(request.query_params)
    done = request.query_params.get("reviewed", "")
    return _page("outcomes.html", request, db, f, me, {**pages.outcomes(db, schema, f), "alert": None,
                 "reviewed": pages.reviewed(db, int(done)) if done.isdigit() and len(done) < 19 else None})


@router.get("/learning", response_class=HTMLResponse)
def learning(request: Request, db: DbDep, loaded: MaybeModelDep, me: ViewerDep):
    """Learning sessions with their loss curves and continual metrics (REM, held-out accuracy); model versions."""
    f = DashboardFilter.parse(request.query_params)
    return _page("learning.html", request, db, f, me, pages.learning(db, loaded, f))


@router.get("/graph", response_class=HTMLResponse)
def graph(request: Request, db: DbDep, schema: SchemaDep, loaded: MaybeModelDep, me: ViewerDep, view: str = "entities"):
    """Knowledge-graph statistics (Tables 1–2) and the embeddings in polar coordinates (Fig. 3); `view`:
    entities (one point each) or dimensions (one point per embedding dimension, as in the paper)."""
    f = DashboardFilter.parse(request.query_params)
    body = pages.graph(db, schema, loaded, f, view)
    return _page("graph.html", request, db, f, me, body, keep={"view": body["view"]})


@router.get("/demonstrations", response_class=HTMLResponse)
def demonstrations(request: Request, db: DbDep, schema: SchemaDep, me: EngineerDep):
    """What GET /v1/demonstrations would answer for the filters: per task the parameters that succeeded, which
    tries its jobs were and the triples the graph lacks; the tasks the graph holds already or that cannot be
    used, and why; the command that fetches the upload (admin keys only, as for the route)."""
    f = DashboardFilter.parse(request.query_params)
    return _page("demonstrations.html", request, db, f, me, pages.demonstrations(db, schema, f))


async def _form(request: Request) -> dict[str, str] | None:
    """A posted form's fields (the first value of each); None when it has more fields than a form here has."""
    try:
        form = parse_qs((await request.body()).decode("utf-8", "replace"), max_num_fields=10)
    except ValueError:
        return None
    return {name: values[0] for name, values in form.items()}


def _form_problem(request: Request, form: dict[str, str] | None) -> str | None:
    """Why a posted form is not one of this dashboard's pages' (None: it is). A Bearer-keyed script needs no
    form token: no other site can make a browser send its header."""
    if form is None:
        return "the form has more fields than it should; nothing changed"
    if not _same_origin(request):
        return "the form was sent from another site; nothing changed"
    if request.headers.get("authorization", "").lower().startswith("bearer "):
        return None
    cookie = request.cookies.get(auth.COOKIE, "")
    if not auth.form_token_ok(request.app.state.secret, cookie, form.get("csrf", "")):
        return "the form did not come from this dashboard session (reload the page and try again); nothing changed"
    return None


def _decided(request: Request, me: auth.Viewer, form: dict[str, str] | None, act: Callable[[], None],
             job_id: int) -> Response:
    """Run a review decision from the outcomes page: back to the page it came from (`next`) with a notice of
    what became of the job, or the page again with what stopped it and the answer's status."""
    state = request.app.state
    target = _safe_next((form or {}).get("next"))
    if urlsplit(target).path != PREFIX:  # the review panel is on the outcomes page
        target = PREFIX
    query = urlencode([(k, v) for k, v in parse_qsl(urlsplit(target).query) if k != "reviewed"])  # the last notice goes
    target = PREFIX + (f"?{query}" if query else "")
    problem, status = _form_problem(request, form), 403
    if problem is None:
        try:
            act()
        except IrmkgError as exc:  # not held any more, parameters that do not fit, no such job
            problem, status = exc.message + "".join(f"; {d}" for d in exc.details), STATUS.get(exc.code, 400)
        else:
            return RedirectResponse(f"{target}{'&' if query else '?'}reviewed={job_id}", status_code=303)
    f = DashboardFilter.parse(dict(parse_qsl(query)))
    body = {**pages.outcomes(state.db, state.schema, f), "alert": problem, "reviewed": None}
    return _page("outcomes.html", request, state.db, f, me, body, status=status)


@router.post("/jobs/{job_id}/release", response_class=HTMLResponse)
async def release_job(job_id: int, request: Request, me: ViewerDep):
    """Release a held job from the review panel: as the model planned it when the gripper, force and component
    chosen are the plan's, else with them (the job then counts as the person's choice, as with the API)."""
    form = await _form(request)
    state = request.app.state

    def act() -> None:
        plan = jobs_service.get_job(state.db, job_id).parameters or {}
        chosen = Parameters(*((form or {}).get(k) or plan.get(k) or "" for k in ("gripper", "force", "component")))
        same = chosen == Parameters(plan.get("gripper"), plan.get("force"), plan.get("component"))
        jobs_service.release(state.db, state.schema, job_id, by=f"{me.name} (key {me.key_id})",
                             parameters=None if same else chosen)

    return await run_in_threadpool(_decided, request, me, form, act, job_id)


@router.post("/jobs/{job_id}/cancel", response_class=HTMLResponse)
async def cancel_job(job_id: int, request: Request, me: ViewerDep):
    """Cancel a held job from the review panel (it never runs). A job no longer held is left as it is."""
    form = await _form(request)
    state = request.app.state

    return await run_in_threadpool(_decided, request, me, form, lambda: jobs_service.cancel_held(state.db, job_id), job_id)


@router.get("/login", response_class=HTMLResponse)
def login_form(next: str = PREFIX):
    return HTMLResponse(render("login.html", error=None, next=_safe_next(next), viewer=None))


def _same_origin(request: Request) -> bool:
    origin = request.headers.get("origin")
    return origin is None or origin == f"{request.url.scheme}://{request.url.netloc}"


@router.post("/login", response_class=HTMLResponse)
async def login(request: Request):
    """Check the key from the form; a client or admin key gets a session cookie and goes on to `next`."""
    form = await _form(request)
    if form is None:
        return HTMLResponse(render("login.html", error="the form has more fields than it should", next=PREFIX,
                                   viewer=None), 400)
    target = _safe_next(form.get("next") or PREFIX)
    if not _same_origin(request):
        return HTMLResponse(render("login.html", error="the form was sent from another site", next=target, viewer=None), 403)
    state = request.app.state
    try:
        who = auth.by_key(state.db, state.secret, form.get("api_key", ""))
    except auth.LoginRequired as exc:
        return HTMLResponse(render("login.html", error=str(exc), next=target, viewer=None), 401)
    except auth.NotAllowed as exc:
        return HTMLResponse(render("login.html", error=str(exc), next=target, viewer=None), 403)
    response = RedirectResponse(target, status_code=303)
    response.set_cookie(auth.COOKIE, auth.session_cookie(state.secret, who.key_id), max_age=auth.SESSION_S, path=PREFIX,
                        httponly=True, samesite="strict", secure=request.url.scheme == "https")
    return response


@router.post("/logout")
async def logout(request: Request):
    """Sign out: ends every dashboard session of the key opened until now (a copied cookie too)."""
    response = RedirectResponse(f"{PREFIX}/login", status_code=303)
    if _same_origin(request):
        if cookie := request.cookies.get(auth.COOKIE):
            await run_in_threadpool(auth.sign_out, request.app.state.db, request.app.state.secret, cookie)
        response.delete_cookie(auth.COOKIE, path=PREFIX)
    return response


@router.get("/static/{name}")
def asset(name: str):
    """plotly.js from the installed plotly package, and the dashboard's own script and styles."""
    path = ASSETS.get(name)
    if path is None:
        return Response(status_code=404)
    return FileResponse(path, media_type=MEDIA[path.suffix], headers={"Cache-Control": "public, max-age=3600"})

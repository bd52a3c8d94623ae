"""The survey web app (ASGI, Starlette): serves the built site and stores answers as they arrive.

JSON API (all bodies JSON objects, at most :data:`MAX_BODY` bytes; participants authenticate
with the opaque token from ``/api/start`` in the ``X-Participant-Token`` header, so one
participant can reach only their own record):

===========================  ===========================================================
``POST /api/start``          ``{"consent": true}`` → new participant, token, stored orders
``GET  /api/state``          where the participant is: demographics/training done, the
                             part-2/part-3 orders with answered/started flags
``POST /api/demographics``   ``{"gender", "age", "robotics_experience"}`` (once)
``POST /api/training_done``  ``{}``
``POST /api/trial_start``    ``{"part", "position", "video_id"}`` before a video plays
``POST /api/answer``         part 2: ``weird`` (0|1) [+ ``weird_agent``, ``click_x``,
                             ``click_y`` when 1]; part 3: ``judged_human`` (0|1),
                             ``naturalness`` (1–5); optional ``rt_ms``, ``resumed``
``POST /api/event``          ``{"type": "blur"|"focus"|…, "part", "position", "t_ms"}``
``GET  /api/export/<f>.csv`` researcher download (``Authorization: Bearer <token>``),
                             only when the server was given an export token
===========================  ===========================================================

Trials must be answered in order; a video that already started is never replayed (a reload
resumes at the next unanswered trial and re-asks only the questions of an interrupted one).
Every response carries a restrictive Content-Security-Policy.
"""
from __future__ import annotations

import hmac
import json
import math
import re
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

# the value domains of export format v1 (what the server accepts is what the export may hold)
from analysis.schema import AGE_RANGE, EXPERIENCE_RANGE, GENDERS, NATURALNESS_RANGE
from pipeline.errors import InputError

from .db import Store
from .export import export_tables
from .study import Study, nearest_arrow

#: Largest accepted request body (bytes); the biggest legitimate one is an answer (~200 B).
MAX_BODY = 2048
#: Events (blur/focus/…) accepted per participant; more is abuse, not attention lapses.
MAX_EVENTS = 2000
EVENT_TYPES = ("blur", "focus", "fullscreenenter", "fullscreenexit", "hidden", "visible", "video_paused",
               "video_stalled")
TOKEN_RE = re.compile(r"^[A-Za-z0-9_-]{43}$")
EXPORT_FILES = ("participants.csv", "responses.csv", "events.csv")

#: jsPsych's plugins write inline style attributes, hence 'unsafe-inline' for styles only;
#: scripts are same-origin files (no inline script, no eval), nothing may frame the page.
CSP = ("default-src 'none'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
       "media-src 'self' blob:; connect-src 'self'; font-src 'self' data:; base-uri 'none'; form-action 'none'; "
       "frame-ancestors 'none'")
SECURITY_HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=()"),
]


class ApiError(Exception):
    def __init__(self, status: int, message: str, field: str | None = None):
        super().__init__(message)
        self.status, self.message, self.field = status, message, field


class SafeJSON(JSONResponse):
    """JSON with <, >, & escaped, so no response can be sniffed or embedded as HTML."""

    def render(self, content) -> bytes:
        s = json.dumps(content, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
        return s.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026").encode()


class Limits:
    """ASGI middleware: body size limit and security headers on every response."""

    def __init__(self, app, max_body: int = MAX_BODY):
        self.app, self.max_body = app, max_body

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        path = scope.get("path", "")

        async def send_wrapped(message):
            if message["type"] == "http.response.start":
                headers = [h for h in message.get("headers", []) if h[0].lower() not in dict(SECURITY_HEADERS)]
                headers += SECURITY_HEADERS
                if path.startswith("/api/"):
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        async def reject(status, text):
            body = SafeJSON({"error": text}).body
            await send_wrapped({"type": "http.response.start", "status": status,
                                "headers": [(b"content-type", b"application/json"),
                                            (b"content-length", str(len(body)).encode())]})
            await send_wrapped({"type": "http.response.body", "body": body})

        # raw path checks before routing: no traversal segments, encoded or not
        raw = scope.get("raw_path") or path.encode()
        low = raw.lower()
        if b".." in raw or b"%2e" in low or b"%2f" in low or b"%5c" in low or b"\\" in raw or b"\x00" in raw \
                or ".." in path:
            return await reject(400, "bad path")
        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None:
            if not declared.isdigit() or int(declared) > self.max_body:
                return await reject(413, "request too large")
        total = 0
        too_big = False

        async def receive_limited():
            nonlocal total, too_big
            msg = await receive()
            if msg["type"] == "http.request":
                total += len(msg.get("body", b""))
                if total > self.max_body:
                    too_big = True
                    raise ApiError(413, "request too large")
            return msg

        try:
            await self.app(scope, receive_limited, send_wrapped)
        except ApiError:
            if too_big:
                return await reject(413, "request too large")
            raise


def _no_dupes(pairs):
    d = {}
    for k, v in pairs:
        if k in d:
            raise ApiError(400, "duplicate key in JSON")
        d[k] = v
    return d


def _bad_constant(c):
    raise ApiError(400, "NaN/Infinity not allowed")


async def read_json(request: Request, allowed: set[str]) -> dict:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        raise ApiError(415, "content-type must be application/json")
    body = await request.body()
    try:
        data = json.loads(body.decode("utf-8"), object_pairs_hook=_no_dupes, parse_constant=_bad_constant)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ApiError(400, "body is not valid JSON") from None
    except RecursionError:  # "[[[[…" fits in MAX_BODY yet nests past the parser's recursion limit
        raise ApiError(400, "JSON nested too deeply") from None
    if not isinstance(data, dict):
        raise ApiError(422, "body must be a JSON object")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ApiError(422, "unknown field", field=str(unknown[0])[:40])
    return data


def get_int(d: dict, name: str, lo: int, hi: int, *, required: bool = True) -> int | None:
    v = d.get(name)
    if v is None:
        if required:
            raise ApiError(422, "required", field=name)
        return None
    if type(v) is not int or not lo <= v <= hi:
        raise ApiError(422, f"must be an integer in [{lo}, {hi}]", field=name)
    return v


def get_num(d: dict, name: str, lo: float, hi: float) -> float:
    v = d.get(name)
    if type(v) not in (int, float) or not math.isfinite(v) or not lo <= v <= hi:
        raise ApiError(422, f"must be a number in [{lo}, {hi}]", field=name)
    return float(v)


class SurveyApp:
    """The app's state: the study, the store, the site folder and the optional export token."""

    def __init__(self, study: Study, store: Store, site: Path, export_token: str | None = None):
        self.study, self.store, self.site = study, store, Path(site)
        self.export_token = export_token
        self.n_total = len(study.part2) + len(study.part3)

    # --- helpers --------------------------------------------------------------------
    def _participant(self, request: Request):
        token = request.headers.get("x-participant-token", "")
        if not TOKEN_RE.match(token):
            raise ApiError(401, "missing or malformed participant token")
        p = self.store.participant(token)
        if p is None:
            raise ApiError(401, "unknown participant token")
        return p

    def _check_trial(self, p, part, position, video_id):
        if p["demographics_at"] is None or p["training_done_at"] is None:
            raise ApiError(409, "demographics and training come first")
        orders = self.store.orders(p["seq"])
        ids = orders[part]
        if position > len(ids):
            raise ApiError(422, f"must be an integer in [1, {len(ids)}]", field="position")
        if not isinstance(video_id, str) or ids[position - 1] != video_id:
            raise ApiError(422, "video_id does not match this participant's trial", field="video_id")
        answers = self.store.answers(p["seq"])
        if part == 3 and any((2, i + 1) not in answers for i in range(len(orders[2]))):
            raise ApiError(409, "part 2 is not finished")
        if any((part, i) not in answers for i in range(1, position)):
            raise ApiError(409, "earlier trials are unanswered")
        return answers

    # --- endpoints ------------------------------------------------------------------
    async def start(self, request: Request):
        d = await read_json(request, {"consent"})
        if d.get("consent") is not True:
            raise ApiError(422, "consent must be true", field="consent")
        token, pid = self.store.create_participant()
        return SafeJSON({"token": token, "participant_id": pid})

    async def state(self, request: Request):
        p = self._participant(request)
        orders, answers, starts = self.store.orders(p["seq"]), self.store.answers(p["seq"]), self.store.starts(p["seq"])
        parts = {f"part{k}": [{"position": i + 1, "video_id": v, "answered": (k, i + 1) in answers,
                               "started": (k, i + 1) in starts} for i, v in enumerate(ids)]
                 for k, ids in orders.items()}
        return SafeJSON({"participant_id": p["participant_id"], "demographics": p["demographics_at"] is not None,
                         "training_done": p["training_done_at"] is not None, "training": self.study.training,
                         "completed": p["completed_at"] is not None, **parts})

    async def demographics(self, request: Request):
        p = self._participant(request)
        d = await read_json(request, {"gender", "age", "robotics_experience"})
        if d.get("gender") not in GENDERS:
            raise ApiError(422, f"must be one of {', '.join(GENDERS)}", field="gender")
        age = get_int(d, "age", *AGE_RANGE)
        exp = get_int(d, "robotics_experience", *EXPERIENCE_RANGE)
        if not self.store.set_demographics(p["seq"], d["gender"], age, exp):
            raise ApiError(409, "demographics already recorded")
        return SafeJSON({"ok": True})

    async def training_done(self, request: Request):
        p = self._participant(request)
        await read_json(request, set())
        if p["demographics_at"] is None:
            raise ApiError(409, "demographics come first")
        self.store.set_training_done(p["seq"])
        return SafeJSON({"ok": True})

    async def trial_start(self, request: Request):
        p = self._participant(request)
        d = await read_json(request, {"part", "position", "video_id"})
        part = get_int(d, "part", 2, 3)
        position = get_int(d, "position", 1, 99)
        answers = self._check_trial(p, part, position, d.get("video_id"))
        if (part, position) in answers:
            raise ApiError(409, "trial already answered")
        first = self.store.record_start(p["seq"], part, position)
        return SafeJSON({"first": first})

    async def answer(self, request: Request):
        p = self._participant(request)
        d = await read_json(request, {"part", "position", "video_id", "weird", "weird_agent", "click_x", "click_y",
                                      "judged_human", "naturalness", "rt_ms", "resumed"})
        part = get_int(d, "part", 2, 3)
        position = get_int(d, "position", 1, 99)
        video_id = d.get("video_id")
        answers = self._check_trial(p, part, position, video_id)
        v = {"rt_ms": get_int(d, "rt_ms", 0, 86_400_000, required=False)}
        resumed = d.get("resumed", False)
        if type(resumed) is not bool:
            raise ApiError(422, "must be true or false", field="resumed")
        if part == 2:
            for k in ("judged_human", "naturalness"):
                if k in d:
                    raise ApiError(422, "not a part-2 field", field=k)
            v["weird"] = get_int(d, "weird", 0, 1)
            if v["weird"] == 1:
                lf = self.study.last_frame[video_id]
                v["click_x"] = get_num(d, "click_x", 0, lf.width)
                v["click_y"] = get_num(d, "click_y", 0, lf.height)
                v["weird_agent"] = get_int(d, "weird_agent", 0, 10_000)
                if v["weird_agent"] != nearest_arrow(lf.arrows, lf.x, lf.y, v["click_x"], v["click_y"]):
                    raise ApiError(422, "is not the arrow nearest to the click", field="weird_agent")
            else:
                for k in ("weird_agent", "click_x", "click_y"):
                    if d.get(k) is not None:
                        raise ApiError(422, "only when weird = 1", field=k)
        else:
            for k in ("weird", "weird_agent", "click_x", "click_y"):
                if k in d:
                    raise ApiError(422, "not a part-3 field", field=k)
            v["judged_human"] = get_int(d, "judged_human", 0, 1)
            v["naturalness"] = get_int(d, "naturalness", *NATURALNESS_RANGE)
        old = answers.get((part, position))
        if old is not None:
            same = all(old[k] == v.get(k) for k in ("weird", "weird_agent", "judged_human", "naturalness"))
            if same:  # a retried request: acknowledge, store nothing new
                return SafeJSON({"ok": True, "duplicate": True})
            raise ApiError(409, "trial already answered")
        if (part, position) not in self.store.starts(p["seq"]):
            raise ApiError(409, "the video of this trial was not started")
        self.store.record_answer(p["seq"], part, position, video_id, v, resumed, self.n_total)
        return SafeJSON({"ok": True, "duplicate": False})

    async def event(self, request: Request):
        p = self._participant(request)
        d = await read_json(request, {"type", "part", "position", "t_ms"})
        if d.get("type") not in EVENT_TYPES:
            raise ApiError(422, f"must be one of {', '.join(EVENT_TYPES)}", field="type")
        part = get_int(d, "part", 0, 3, required=False)
        position = get_int(d, "position", 0, 99, required=False)
        t_ms = get_int(d, "t_ms", 0, 86_400_000 * 7, required=False)
        if self.store.count_events(p["seq"]) >= MAX_EVENTS:
            raise ApiError(429, "too many events")
        self.store.record_event(p["seq"], d["type"], part, position, t_ms)
        return SafeJSON({"ok": True})

    async def export(self, request: Request):
        name = request.path_params["name"]
        if not self.export_token or name not in EXPORT_FILES:
            raise ApiError(404, "not found")
        auth = request.headers.get("authorization", "")
        if not (auth.startswith("Bearer ") and hmac.compare_digest(auth[7:].encode(), self.export_token.encode())):
            raise ApiError(403, "export token required")
        texts = export_tables(self.store.con, self.study)
        text = texts[EXPORT_FILES.index(name)]
        return Response(text, media_type="text/csv; charset=utf-8",
                        headers={"content-disposition": f'attachment; filename="{name}"'})


def require_site(site: str | Path) -> Path:
    """``site`` if it holds a built survey, else an :class:`InputError` naming the missing file."""
    site = Path(site)
    if not (site / "index.html").is_file():
        raise InputError("site not built (run `python -m survey build --build BUILD`)", path=site / "index.html")
    return site


def create_app(study: Study, store: Store, site: str | Path, *, export_token: str | None = None) -> Starlette:
    """The ASGI app: API routes plus the static site (nothing outside ``site`` is served)."""
    site = require_site(site)
    s = SurveyApp(study, store, site, export_token=export_token)

    def wrap(fn):
        async def endpoint(request: Request):
            try:
                return await fn(request)
            except ApiError as err:
                body = {"error": err.message}
                if err.field is not None:
                    body["field"] = err.field
                return SafeJSON(body, status_code=err.status)
        return endpoint

    routes = [
        Route("/api/start", wrap(s.start), methods=["POST"]),
        Route("/api/state", wrap(s.state), methods=["GET"]),
        Route("/api/demographics", wrap(s.demographics), methods=["POST"]),
        Route("/api/training_done", wrap(s.training_done), methods=["POST"]),
        Route("/api/trial_start", wrap(s.trial_start), methods=["POST"]),
        Route("/api/answer", wrap(s.answer), methods=["POST"]),
        Route("/api/event", wrap(s.event), methods=["POST"]),
        Route("/api/export/{name}", wrap(s.export), methods=["GET"]),
        Route("/api/{rest:path}", wrap(_not_found), methods=["GET", "POST", "PUT", "DELETE", "PATCH"]),
        Mount("/", app=StaticFiles(directory=site, html=True, follow_symlink=False)),
    ]
    app = Starlette(routes=routes)
    app.state.survey = s
    return Limits(app)


async def _not_found(request: Request):
    raise ApiError(404, "not found")

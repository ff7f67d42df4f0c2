"""Python client of the grainlab REST API: submit studies, follow them, get results as xarray.

>>> from client import Client
>>> with Client("http://127.0.0.1:8000", token="dev-token") as gl:
...     study = gl.submit("studies/demo-triaxial.yaml")
...     gl.wait(study["id"])                       # progress bar; raises StudyFailed on failure
...     ds = gl.dataset(study["id"])               # xarray.Dataset, cases stacked along swept parameters
...     ds.deviatoric_stress.sel(beta_r=0.2)
...     best = gl.calibration(cal_id).best         # a calibration study's best parameters (dict)

Connection errors and 5xx answers are retried with bounded exponential backoff
(``retries``, ``backoff``, ``backoff_max``); 4xx answers raise :class:`ApiError`
carrying the API's field-level ``detail``.
"""

from __future__ import annotations

import copy
import json
import os
import random
import secrets
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import httpx

if TYPE_CHECKING:  # pragma: no cover
    import xarray

DEFAULT_URL = "http://127.0.0.1:8000"
DEFAULT_TOKEN = "dev-token"  # the development server's default write token
FINAL_STATES = ("done", "failed", "cancelled")


def default_url() -> str:
    """The API address from the environment: ``GRAINLAB_URL``, else the local stack on
    ``GRAINLAB_PORT`` (the port ``make up`` serves on), else :data:`DEFAULT_URL`."""
    url = os.environ.get("GRAINLAB_URL")
    if url:
        return url
    port = os.environ.get("GRAINLAB_PORT")
    return f"http://127.0.0.1:{port}" if port else DEFAULT_URL

# Every (method, path template) this client calls; tests/client/test_openapi.py checks them against /openapi.json.
ENDPOINTS: tuple[tuple[str, str], ...] = (
    ("get", "/api/health"),
    ("post", "/api/studies"),
    ("get", "/api/studies"),
    ("get", "/api/studies/{study_id}"),
    ("get", "/api/studies/{study_id}/cases"),
    ("get", "/api/studies/{study_id}/dataset.nc"),
    ("post", "/api/studies/{study_id}/cancel"),
    ("get", "/api/cases/{case_id}"),
    ("get", "/api/cases/{case_id}/result.nc"),
    ("get", "/api/cases/{case_id}/log"),
    ("post", "/api/cases/{case_id}/retry"),
)


class FieldError(TypedDict, total=False):
    """One item of an error body's ``detail``: where, what, and the allowed range."""

    loc: list[str | int]
    msg: str
    type: str
    allowed: str | None


class Study(TypedDict, total=False):
    """A study as the API returns it (``StudyPublic``; ``StudyCreated`` adds ``cases``)."""

    id: int
    name: str
    kind: str
    state: str
    progress: float
    counts: dict[str, int]
    total: int
    priority: int
    swept: list[str]
    spec: dict[str, Any]
    created_at: str
    calibration: Calibration | None
    cases: list[Case]


class Trial(TypedDict, total=False):
    """One trial of a calibration (``TrialPublic``): its free values, state, misfit and cases."""

    number: int
    params: dict[str, Any]
    state: str
    misfit: float | None
    parts: list[dict[str, Any]]
    reason: str | None
    cases: list[int]


class Calibration(TypedDict, total=False):
    """A calibration study's progress (``CalibrationPublic``, the ``calibration`` of a study)."""

    state: str
    method: str
    trials: int
    parallel: int | None
    proposed: int
    counts: dict[str, int]
    best: Trial | None
    history: list[Trial]
    importance: dict[str, float] | None
    reason: str | None


@dataclass
class CalibrationResult:
    """What :meth:`Client.calibration` returns: the best trial's parameters and misfit, the misfit
    history, every trial, the study's dataset and the study itself."""

    best: dict[str, Any]
    misfit: float | None
    history: list[float | None]
    trials: list[Trial]
    dataset: xarray.Dataset | None
    study: Study
    path: Path | None = None


class Case(TypedDict, total=False):
    """A case as the API returns it (``CasePublic``)."""

    id: int
    study_id: int
    kind: str
    hash: str
    params: dict[str, Any]
    point: dict[str, Any]
    state: str
    progress: float
    status: dict[str, Any]
    specimen: str | None
    cache_hit: bool
    source_case_id: int | None
    attempts: list[dict[str, Any]]
    summary: dict[str, Any]
    reason: str | None
    created_at: str
    updated_at: str


class GrainlabError(Exception):
    """Base class of the client's errors."""


class ApiError(GrainlabError):
    """The API refused the request (4xx). ``detail`` is the API's field-level list (or a message)."""

    def __init__(self, status: int, detail: list[FieldError] | str, method: str = "", url: str = ""):
        self.status = status
        self.detail = detail
        self.method = method
        self.url = url
        super().__init__(self._message())

    @property
    def errors(self) -> list[FieldError]:
        """``detail`` as a list of field errors (a plain message becomes one item with an empty ``loc``)."""
        if isinstance(self.detail, list):
            return self.detail
        return [{"loc": [], "msg": str(self.detail), "type": "error"}]

    def _message(self) -> str:
        lines = [f"{self.status} {self.method} {self.url}".strip()]
        for err in self.errors:
            where = ".".join(str(p) for p in err.get("loc") or [])
            lines.append(f"{where}: {err.get('msg', '')}" if where else str(err.get("msg", "")))
        return lines[0] + ": " + "; ".join(lines[1:]) if len(lines) > 1 else lines[0]

    @classmethod
    def from_response(cls, response: httpx.Response) -> ApiError:
        try:
            body = response.json()
            detail = body.get("detail", body) if isinstance(body, dict) else body
        except ValueError:
            detail = response.text.strip() or response.reason_phrase
        if not isinstance(detail, (list, str)):
            detail = json.dumps(detail)
        return cls(response.status_code, detail, response.request.method, str(response.request.url))


class ServerError(GrainlabError):
    """The API could not be reached or answered 5xx, even after the retries. ``status`` is None if unreachable."""

    def __init__(self, message: str, status: int | None = None, attempts: int = 1):
        self.status = status
        self.attempts = attempts
        super().__init__(message)


class StudyFailed(GrainlabError):
    """A waited-for study ended failed or cancelled. ``failures`` lists its unfinished cases and their reasons."""

    def __init__(self, study: Study, failures: list[dict[str, Any]]):
        self.study = study
        self.state = study.get("state", "failed")
        self.failures = failures
        lines = [f"study {study.get('id')} ({study.get('name', '')}) is {self.state}: "
                 f"{study.get('counts', {}).get('done', 0)}/{study.get('total', '?')} cases done"]
        for f in failures[:20]:
            point = ", ".join(f"{k}={v}" for k, v in (f.get("point") or {}).items())
            lines.append(f"  case {f['case_id']} [{f['state']}]{' ' + point if point else ''}: "
                         f"{f.get('reason') or 'no reason given'}")
        if len(failures) > 20:
            lines.append(f"  ... and {len(failures) - 20} more")
        super().__init__("\n".join(lines))


class WaitTimeout(GrainlabError, TimeoutError):
    """The study did not finish within the time given to :meth:`Client.wait`."""


class Client:
    """A grainlab API client.

    ``url`` defaults to :func:`default_url` (``GRAINLAB_URL``, else ``GRAINLAB_PORT`` on
    127.0.0.1, else ``http://127.0.0.1:8000``), ``token`` to ``GRAINLAB_API_TOKEN`` (else
    ``dev-token``). Transient failures (connection errors,
    5xx) are retried ``retries`` times, sleeping ``backoff · 2^n`` seconds (jittered,
    at most ``backoff_max``) between attempts.
    """

    def __init__(self, url: str | None = None, token: str | None = None, *, timeout: float = 30.0,
                 retries: int = 5, backoff: float = 0.5, backoff_max: float = 10.0,
                 transport: httpx.BaseTransport | None = None):
        self.url = (url or default_url()).rstrip("/")
        self.token = token if token is not None else os.environ.get("GRAINLAB_API_TOKEN", DEFAULT_TOKEN)
        self.retries = max(0, int(retries))
        self.backoff = max(0.0, float(backoff))
        self.backoff_max = max(0.0, float(backoff_max))
        headers = {"Accept": "application/json", "User-Agent": "grainlab-client"}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout, transport=transport)
        self._revalidated: dict[str, tuple[str, Any]] = {}   # path -> (ETag, body) of its last 200

    # -- plumbing ---------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the underlying connection pool."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client({self.url!r})"

    def _delay(self, attempt: int, response: httpx.Response | None) -> float:
        delay = min(self.backoff_max, self.backoff * 2 ** attempt) * random.uniform(0.5, 1.0)
        retry_after = response.headers.get("retry-after", "") if response is not None else ""
        if retry_after.isdigit():
            delay = max(delay, min(self.backoff_max, float(retry_after)))
        return delay

    def _send(self, method: str, path: str, *, idempotent: bool = True, stream: bool = False,
              **kwargs: Any) -> httpx.Response:
        """One request, retried on transient failures; 4xx raise ApiError. Streamed responses must be closed.

        Non-idempotent requests are retried only when the server cannot have acted on them
        (connection refused, 502/503/504), so a submission is never stored twice by a retry.
        """
        attempt = 0
        while True:
            response: httpx.Response | None = None
            try:
                request = self._http.build_request(method, path, **kwargs)
                response = self._http.send(request, stream=stream)
            except httpx.TransportError as exc:
                safe = idempotent or isinstance(exc, (httpx.ConnectError, httpx.ConnectTimeout))
                if not safe or attempt >= self.retries:
                    raise ServerError(f"cannot reach {self.url} ({method} {path}): {exc or type(exc).__name__} "
                                      f"after {attempt + 1} attempt(s)", None, attempt + 1) from exc
            else:
                status = response.status_code
                if status < 400:
                    return response
                if stream:
                    response.read()
                    response.close()
                if status < 500:
                    raise ApiError.from_response(response)
                safe = idempotent or status in (502, 503, 504)
                if not safe or attempt >= self.retries:
                    raise ServerError(f"{status} from {method} {path} after {attempt + 1} attempt(s): "
                                      f"{response.text[:500]}", status, attempt + 1)
            time.sleep(self._delay(attempt, response))
            attempt += 1

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self._send(method, path, **kwargs).json()

    # -- reads ------------------------------------------------------------------------------------

    def health(self) -> dict[str, Any]:
        """``GET /api/health`` (a 503 answer is returned, not raised: it says what is down)."""
        try:
            response = self._http.get("/api/health")
        except httpx.TransportError as exc:
            raise ServerError(f"cannot reach {self.url}: {exc}") from exc
        return response.json()

    def studies(self, *, limit: int = 50, offset: int = 0, kind: str | None = None, state: str | None = None,
                name: str | None = None) -> list[Study]:
        """Studies, newest first (one page of ``limit``), optionally filtered."""
        params = {k: v for k, v in {"limit": limit, "offset": offset, "kind": kind, "state": state,
                                    "name": name}.items() if v is not None}
        return self._json("GET", "/api/studies", params=params)["items"]

    def _json_revalidated(self, path: str) -> Any:
        """A GET that sends the ETag of the last answer to `path`: on 304 the stored body is returned
        (a copy), so a poll of a study that has not changed costs the server no body."""
        known = self._revalidated.get(path)
        response = self._send("GET", path, headers={"If-None-Match": known[0]} if known else {})
        if response.status_code == 304 and known:
            return copy.deepcopy(known[1])
        body = response.json()
        if response.headers.get("etag"):
            self._revalidated[path] = (response.headers["etag"], copy.deepcopy(body))
        return body

    def study(self, study_id: int) -> Study:
        """One study: state, counts of cases by state, progress 0..1."""
        return self._json_revalidated(f"/api/studies/{int(study_id)}")

    def cases(self, study_id: int) -> list[Case]:
        """Every case of a study (all pages)."""
        out: list[Case] = []
        while True:
            page = self._json("GET", f"/api/studies/{int(study_id)}/cases", params={"offset": len(out)})
            out.extend(page["items"])
            if not page["items"] or len(out) >= page["total"]:
                return out

    def case(self, case_id: int) -> Case:
        """One case, with its attempts."""
        return self._json("GET", f"/api/cases/{int(case_id)}")

    def log(self, case_id: int, lines: int = 200) -> str:
        """The tail of the YADE log of the case's last attempt (for token holders: the read token when the
        service has one, else the write token)."""
        return self._send("GET", f"/api/cases/{int(case_id)}/log", params={"lines": lines}).text

    # -- writes -----------------------------------------------------------------------------------

    def submit(self, spec: Mapping[str, Any] | str | os.PathLike[str]) -> Study:
        """Submit a StudySpec (a dict, or the path of a .yaml/.yml/.json file); returns the study and its cases."""
        if isinstance(spec, Mapping):
            body, ctype = json.dumps(dict(spec), allow_nan=False).encode(), "application/json"
        else:
            path = Path(spec)
            body = path.read_bytes()
            ctype = "application/yaml" if path.suffix.lower() in (".yaml", ".yml") else "application/json"
        return self._json("POST", "/api/studies", content=body, headers={"Content-Type": ctype},
                          idempotent=False)

    def cancel(self, study_id: int) -> list[int]:
        """Cancel every unfinished case of the study; returns the ids of the cases cancelled."""
        return self._json("POST", f"/api/studies/{int(study_id)}/cancel")["cancelled"]

    def retry(self, case_id: int) -> Case:
        """Run a failed or cancelled case again (a new attempt); returns the case, queued."""
        return self._json("POST", f"/api/cases/{int(case_id)}/retry")

    # -- following --------------------------------------------------------------------------------

    def follow(self, study_ids: Iterable[int], *, progress: bool = True, interval: float = 1.0,
               timeout: float | None = None,
               on_update: Callable[[Study], None] | None = None) -> dict[int, Study]:
        """Poll studies until each has finished (done, failed or cancelled); returns their last state.

        With ``progress`` one tqdm bar per study is shown (``tqdm.auto``: terminal or notebook).
        ``on_update`` is called with each study whenever it changes. Raises :class:`WaitTimeout`.
        """
        ids = [int(i) for i in study_ids]
        deadline = None if timeout is None else time.monotonic() + timeout
        bars: dict[int, Any] = {}
        last: dict[int, Study] = {}
        finished: dict[int, Study] = {}
        try:
            while True:
                for position, sid in enumerate(ids):
                    if sid in finished:
                        continue
                    study = self.study(sid)
                    if progress:
                        _update_bar(bars, sid, position, study)
                    if on_update is not None and study != last.get(sid):
                        on_update(study)
                    last[sid] = study
                    if study["state"] in FINAL_STATES:
                        finished[sid] = study
                if len(finished) == len(ids):
                    return {sid: finished[sid] for sid in ids}
                if deadline is not None and time.monotonic() > deadline:
                    pending = [sid for sid in ids if sid not in finished]
                    raise WaitTimeout(f"studies {pending} not finished after {timeout} s")
                time.sleep(interval)
        finally:
            for bar in bars.values():
                bar.close()

    def failures(self, study_id: int) -> list[dict[str, Any]]:
        """The study's cases that did not finish: ``case_id``, ``state``, ``point``, ``reason``."""
        out = []
        for case in self.cases(study_id):
            if case["state"] != "done":
                reason = case.get("reason")
                if not reason and case.get("attempts"):
                    reason = case["attempts"][-1].get("reason")
                out.append({"case_id": case["id"], "state": case["state"], "point": case.get("point") or {},
                            "reason": reason})
        return out

    def warnings(self, study_id: int) -> list[dict[str, Any]]:
        """The warnings the simulations of a study's finished cases reported.

        Parameters
        ----------
        study_id : int
            The study.

        Returns
        -------
        list of dict
            One per case with warnings, in case order: ``case_id``, ``point`` (its swept values)
            and ``warnings`` (the texts, from the case's ``summary.warnings``).
        """
        out = []
        for case in self.cases(study_id):
            texts = (case.get("summary") or {}).get("warnings") or []
            if texts:
                out.append({"case_id": case["id"], "point": case.get("point") or {}, "warnings": list(texts)})
        return out

    def wait(self, study_id: int, *, progress: bool = True, interval: float = 1.0,
             timeout: float | None = None) -> Study:
        """Wait for a study with a progress bar; returns it when done.

        Raises :class:`StudyFailed` (with the failed cases' reasons) when it ends failed or
        cancelled, :class:`WaitTimeout` after ``timeout`` seconds.
        """
        study = self.follow([study_id], progress=progress, interval=interval, timeout=timeout)[int(study_id)]
        if study["state"] != "done":
            raise StudyFailed(study, self.failures(study_id))
        return study

    # -- results ----------------------------------------------------------------------------------

    def download(self, path: str, dest: str | os.PathLike[str]) -> Path:
        """Stream an API file (e.g. ``/api/studies/3/dataset.nc``) to ``dest`` atomically; returns ``dest``."""
        dest = Path(dest)
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f".{dest.name}.{secrets.token_hex(6)}.part")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the user's umask applies, as with open()
        try:
            with os.fdopen(fd, "wb") as out:
                response = self._send("GET", path, stream=True)
                try:
                    for chunk in response.iter_bytes(1 << 20):
                        out.write(chunk)
                finally:
                    response.close()
            os.replace(tmp, dest)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return dest

    def download_dataset(self, study_id: int, dest: str | os.PathLike[str]) -> Path:
        """Save the study's combined netCDF file to ``dest``."""
        return self.download(f"/api/studies/{int(study_id)}/dataset.nc", dest)

    def download_case(self, case_id: int, dest: str | os.PathLike[str]) -> Path:
        """Save one case's netCDF file to ``dest``."""
        return self.download(f"/api/cases/{int(case_id)}/result.nc", dest)

    def _open(self, path: str) -> xarray.Dataset:
        import xarray as xr

        with tempfile.TemporaryDirectory(prefix="grainlab-") as tmp:
            local = self.download(path, Path(tmp) / "data.nc")
            with xr.open_dataset(local) as ds:
                return ds.load()

    def dataset(self, study_id: int) -> xarray.Dataset:
        """The study's results as an in-memory ``xarray.Dataset``: cases stacked along the swept parameters."""
        return self._open(f"/api/studies/{int(study_id)}/dataset.nc")

    def calibration(self, study_id: int, dest: str | os.PathLike[str] | None = None) -> CalibrationResult:
        """A calibration study's outcome so far (it does not wait: :meth:`wait` first for the final one).

        Parameters
        ----------
        study_id : int
            A study submitted with a ``calibrate`` block.
        dest : path, optional
            Where to keep the study's netCDF file; left out, it is read from a temporary file that is
            then removed. Either way the dataset is loaded into memory (the file is not held open).

        Returns
        -------
        CalibrationResult
            ``best``: the free parameters of the trial of least misfit (``{}`` while none is scored);
            ``misfit``: its misfit (None likewise); ``history``: every trial's misfit in trial order
            (None for a trial not scored: running, failed or cancelled); ``trials``: the trials
            (:class:`Trial`); ``dataset``: the study's ``xarray.Dataset`` (dimension ``trial``, the free
            parameters as coordinates along it, ``misfit(trial)``, the targets' curves as
            ``target_axial_strain``, ``target_deviatoric_stress``, ``target_volumetric_strain``), None
            while no case has finished; ``study``: the study; ``path``: ``dest`` when given.

        Raises
        ------
        GrainlabError
            The study is a sweep, not a calibration.
        """
        study = self.study(study_id)
        cal = study.get("calibration")
        if not cal:
            raise GrainlabError(f"study {study_id} ({study.get('name', '')}) is a sweep, not a calibration")
        trials = sorted(cal.get("history") or [], key=lambda t: t["number"])
        best = cal.get("best") or {}
        dataset, path = None, None
        if (study.get("counts") or {}).get("done"):
            if dest is None:
                dataset = self.dataset(study_id)
            else:
                import xarray as xr

                path = self.download_dataset(study_id, dest)
                with xr.open_dataset(path) as ds:
                    dataset = ds.load()
        return CalibrationResult(best=dict(best.get("params") or {}), misfit=best.get("misfit"),
                                 history=[t.get("misfit") if t.get("state") == "done" else None for t in trials],
                                 trials=trials, dataset=dataset, study=study, path=path)

    def case_dataset(self, case_id: int) -> xarray.Dataset:
        """One case's results as an in-memory ``xarray.Dataset`` (dimension ``step`` or ``time``)."""
        return self._open(f"/api/cases/{int(case_id)}/result.nc")


def _update_bar(bars: dict[int, Any], sid: int, position: int, study: Study) -> None:
    from tqdm.auto import tqdm

    total = max(int(study.get("total") or 0), 1)
    bar = bars.get(sid)
    if bar is None:
        size: dict[str, Any] = {}
        if not tqdm.__module__.startswith("tqdm.notebook"):  # a terminal (a pty of size 0 gets 100 columns)
            columns, lines = shutil.get_terminal_size((100, 24))
            size = {"ncols": columns, "nrows": lines}
        bar = bars[sid] = tqdm(total=total, position=position, unit="case", leave=True, **size,
                               desc=f"study {sid} {study.get('name', '')}".strip(),
                               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total_fmt} cases "
                                          "[{elapsed}<{remaining}]{postfix}")
    bar.n = round(float(study.get("progress") or 0.0) * total, 3)
    counts = {k: v for k, v in (study.get("counts") or {}).items() if v}
    bar.set_postfix_str(f"{study.get('state')} " + " ".join(f"{k}={v}" for k, v in sorted(counts.items())),
                        refresh=False)
    bar.refresh()

"""One settings object for the API and the workers, from ``GRAINLAB_*`` variables."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

ROOT = Path(__file__).resolve().parent.parent  # the checkout; for an installed grainlab, its site-packages


def default_data_dir() -> Path:
    """``var/`` of the checkout when grainlab runs from one (``make up``); installed with ``pip install .``,
    the user's data directory (``$XDG_DATA_HOME/grainlab``, else ``~/.local/share/grainlab``), never a
    folder beside the installed packages."""
    if (ROOT / "pyproject.toml").is_file():
        return ROOT / "var"
    return Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share") / "grainlab"


class Settings(BaseSettings):
    """Service configuration. Every field can be set as ``GRAINLAB_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="GRAINLAB_", extra="ignore")

    data_dir: Path = Field(default_factory=default_data_dir, description=(
        "Results, specimens, logs and the default SQLite file; var/ of the checkout, or the user's data "
        "directory for an installed grainlab."))
    database_url: str = Field("", description="SQLAlchemy URL; empty means SQLite under data_dir.")
    redis_url: str = "redis://127.0.0.1:6379/0"
    queue: str = Field("grainlab", pattern=r"^[\w.-]+$", description="Celery queue name (one per deployment).")
    port: int = Field(8000, ge=1, le=65535, description="Port of the API and dashboard.")
    api_token: str = Field("dev-token", description="Bearer token required for writes.")
    read_token: str = Field("", description="When set, reads need this token (or the write token) too.")
    environment: str = Field("development", description="'production' refuses the default token.")
    yade_command: str = Field("yade", description="The YADE launcher run in the child process.")
    yade_version: str = Field("", max_length=100, description=(
        "The YADE version this worker reports (its beacon, /api/health, the results it files); empty "
        "means the one the launcher prints (yade_command --version)."))
    yade_threads: int = Field(1, ge=1, le=64, description="OpenMP threads per YADE child.")
    prepare_threads: int | None = Field(None, ge=1, le=64, description=(
        "OpenMP threads of a specimen or layer preparation; unset means yade_threads. A study's cases "
        "wait for their preparation, so on a machine that runs one study at a time 2 pays for large "
        "layers (bench/README.md, \"Threads per case\"); beside other cases it slows them all."))
    yade_allocator: Literal["jemalloc", "system"] = Field("jemalloc", description=(
        "The YADE children's malloc: 'jemalloc' preloads Debian's libjemalloc2 (when installed), faster "
        "than glibc's malloc with the same figures (bench/README.md, \"The children's allocator\"); "
        "'system' keeps glibc's."))
    case_time_limit_s: float = Field(6 * 3600, gt=0, description=(
        "A case's attempt is stopped after this long: at a checkpoint it resumes from in a new attempt when "
        "it has one, else killed."))
    checkpoint_interval_s: float = Field(300.0, gt=0, description=(
        "Wall time between two checkpoints of a running case, the state a next attempt resumes from "
        "after a stop, a crash or a time limit (simulations/TRIAXIAL.md, \"Checkpoints\")."))
    checkpoint_max_share: float = Field(0.025, gt=0, le=1, description=(
        "The most of a case's wall time its checkpoints may take: a save that takes longer than this share "
        "of checkpoint_interval_s stretches the interval (1: no bound)."))
    max_stalled_attempts: int = Field(2, ge=1, description=(
        "A case whose attempts hit case_time_limit_s this many times without a checkpoint beyond the one "
        "they started from fails."))
    max_cases_per_study: int = Field(1000, ge=1)
    max_body_bytes: int = Field(1_000_000, ge=1024)
    rate_limit_per_min: float = Field(120.0, ge=0, description=(
        "Study submissions (and previews) in any minute per caller (bursts of as many), counted in Redis "
        "across every API process of the queue; 0 turns the limit off."))
    allowed_origins: str = Field("", description="Comma-separated extra origins allowed to send writes "
                                                 "(the API's own origin always is).")
    allowed_hosts: str = Field("", description=(
        "Comma-separated host names the API answers to (the Host header; '*.example.org' for a domain) "
        "besides the loopback names and the address a request arrived at; '*' answers to any, for a proxy "
        "that checks Host itself. Other names get 400, so a DNS-rebound page cannot reach the API."))
    trusted_proxies: str = Field("", description=(
        "Comma-separated addresses or networks (CIDR) of reverse proxies whose X-Forwarded-For, "
        "X-Forwarded-Host and X-Forwarded-Proto are believed; from anyone else they are ignored."))
    auth_failures_per_min: float = Field(10.0, ge=0, description=(
        "Failed authentications in any minute per client address, counted in Redis across every API process "
        "of the queue; past them every authenticated request from that address gets 429 until the oldest "
        "failure is a minute old. 0 turns it off."))
    heartbeat_s: float = Field(5.0, gt=0, description=(
        "A worker's beat: its beacon for /api/health is renewed this often and lasts 3 beats; "
        "it sweeps every 2 beats."))
    stale_after_s: float = Field(30.0, gt=0, description=(
        "A running attempt whose heartbeat (about every second while YADE runs) is this old is taken "
        "for lost and its case requeued by a sweep."))
    max_infra_retries: int = Field(3, ge=0)
    worker_ends_at: float = Field(0.0, ge=0, description=(
        "The Unix time at which this worker is stopped (a Slurm pilot's walltime less its drain, set by "
        "its sbatch script; 0: never). It takes no case whose expected duration exceeds the time left."))
    db_patience_s: float = Field(1800.0, gt=0, description=(
        "How long a worker goes on retrying, with backoff, to store a finished case while the database "
        "cannot be reached; past it the case is left running, and a sweep requeues it once the database is back."))

    @field_validator("prepare_threads", mode="before")
    @classmethod
    def _empty_is_unset(cls, value: object) -> object:
        # docker-compose passes GRAINLAB_PREPARE_THREADS through as "" when it is not set
        return None if value == "" else value

    @field_validator("trusted_proxies")
    @classmethod
    def _proxies_are_addresses(cls, value: str) -> str:
        import ipaddress

        for item in filter(None, (i.strip() for i in value.split(","))):
            try:
                ipaddress.ip_network(item, strict=False)
            except ValueError:
                raise ValueError(f"{item!r} is not an IP address or network (CIDR)") from None
        return value

    @property
    def sqlalchemy_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{self.data_dir / 'grainlab.sqlite'}"

    def check(self) -> None:
        if self.environment == "production" and self.api_token == "dev-token":
            raise RuntimeError("GRAINLAB_API_TOKEN must be set in production")


@lru_cache
def get_settings() -> Settings:
    settings = Settings()
    settings.check()
    return settings

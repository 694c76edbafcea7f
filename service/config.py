"""Settings of ``burden serve``: pydantic-settings, read from ``BURDEN_*`` environment variables.

One :class:`Settings` object is made per process (:func:`settings`); tests build their own and
hand them to :func:`burden.service.app.create_app`.
"""

from __future__ import annotations

import difflib
import ipaddress
import math
import os
import re
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, SecretStr, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from burden.model.errors import BurdenError

ENV_PREFIX = "BURDEN_"

DEPLOYMENT_VARIABLES = frozenset({"BURDEN_HEALTH_URL"})
"""``BURDEN_*`` variables of the deployment that are no setting of ``burden serve`` but live in its
environment, so that :func:`unknown_variables` does not take them for misspelt settings:
``BURDEN_HEALTH_URL``, the URL the container's health check asks (deploy/healthcheck.py; by default
``/readyz`` where ``BURDEN_HOST`` and ``BURDEN_PORT`` say the service listens)."""


SQLITE_MAX_BUSY_TIMEOUT_MS = 2**31 - 1
"""SQLite reads ``PRAGMA busy_timeout`` as a C int: a larger value is taken as 0, no waiting at all."""

LARGEST_PAGE = 100_000
"""The largest ``BURDEN_MAX_PAGE``: a page of the log is read and answered in one piece (100,000
summaries are some tens of MB of JSON), and its query asks SQLite for one row more, which must stay
within SQLite's 64-bit integer."""

TIME_UNITS = {"ms": 1e-3, "s": 1.0, "sec": 1.0, "min": 60.0, "h": 3600.0}
"""Seconds in each unit a duration may be written with [s]."""
SIZE_UNITS = {"b": 1, "kb": 1000, "mb": 1000**2, "gb": 1000**3, "k": 1024, "kib": 1024, "m": 1024**2,
              "mib": 1024**2, "g": 1024**3, "gib": 1024**3}
"""Bytes in each unit a size may be written with [B]: ``k``, ``m`` and ``g`` as nginx reads them (1024)."""
SETTING_UNITS = {"busy_timeout_ms": ("ms", 1e-3, TIME_UNITS), "header_timeout_s": ("s", 1.0, TIME_UNITS),
                 "max_body_bytes": ("bytes", 1, SIZE_UNITS)}
"""The numeric settings with a unit: the unit, its size in the units of its table, and the table."""
WITH_UNIT = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z]*)\s*")

EMPTY_PATH_MEANS = {"db": "a SQLite file path or a SQLAlchemy URL, or leave it unset for burden.db",
                    "furnace_file": "a furnace TOML file, or leave it unset for the paper's furnace"}
"""What to give instead of an empty path, by setting."""


class Settings(BaseSettings):
    """Everything a plant installation sets; each field is the variable ``BURDEN_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="forbid", frozen=True)

    db: str = Field("burden.db", description="SQLite file path, or a SQLAlchemy URL such as "
                                             "postgresql+psycopg://user@host/burden (its driver installed).")
    furnace_file: Path | None = Field(None, description="Furnace TOML file; the paper's 1080 m^3 furnace when unset.")
    api_key: SecretStr | None = Field(None, description="When set, POST /v1/dumps and POST /v1/dumps/{dump_id}/void "
                                                       "need it in X-API-Key.")
    host: str = Field("127.0.0.1", description="Address `burden serve` listens on.")
    port: int = Field(8000, ge=0, le=65535, description="Port `burden serve` listens on; 0: one the system picks, "
                                                        "named in the `listening` log line.")
    max_body_bytes: int = Field(1_048_576, ge=1024, description="Larger request bodies get 413.")
    max_page: int = Field(1000, ge=1, le=LARGEST_PAGE,
                          description=f"Largest `limit` of GET /v1/dumps; at most {LARGEST_PAGE} (a page is "
                                      "answered whole).")
    busy_timeout_ms: int = Field(30_000, ge=0, le=SQLITE_MAX_BUSY_TIMEOUT_MS,
                                 description="SQLite busy timeout [ms]; at most 2147483647, the largest SQLite takes.")
    snapshot_every: int = Field(100, ge=0, description="Snapshot the burden state every N dumps; 0: never.")
    dump_preset: str = Field("improved", description="Scene preset used for dumps.")
    dump_effects: dict[str, Any] = Field(default_factory=dict, description="Effects overridden for dumps (JSON).")
    dump_numerics: dict[str, Any] = Field(default_factory=dict, description="Numerics overridden for dumps (JSON).")
    log_level: Literal["debug", "info", "warning", "error"] = Field("info", description="In any case (INFO).")
    whatif_workers: int = Field(2, ge=1, le=64, description="What-ifs computed at once (their own threads).")
    whatif_queue: int = Field(8, ge=0, le=1000, description="What-ifs waiting for a worker; more get 503.")
    whatif_max_cost: float = Field(5000.0, gt=0, allow_inf_nan=False,
                                   description="Largest estimated cost of one what-if (about ms of CPU); more is a "
                                               "422.")
    plots_kept: int = Field(16, ge=0, le=1000, description="Dump plots kept in memory (about 100 kB each).")
    header_timeout_s: float = Field(10.0, gt=0, le=600, allow_inf_nan=False,
                                    description="A connection must send a whole request head within this time [s], "
                                                "and a request body must not pause for longer, nor take longer "
                                                "than this and 1 s for each 4,096 bytes it has sent.")
    max_connections: int = Field(512, ge=1, le=100_000, description="Open connections; more are answered 503 "
                                                                    "and closed at once.")
    allowed_hosts: list[str] | None = Field(
        None, description="Names the service answers to in the Host header (without the port) besides localhost, "
                          '127.0.0.1 and ::1, as a JSON list or between commas; ["*"] or *: any. Unset: those three '
                          "and `host` when `host` is a loopback address, else any.")

    @field_validator("db", "furnace_file", mode="before")
    @classmethod
    def _path_given(cls, value: Any, info: ValidationInfo) -> Any:
        if isinstance(value, str) and not value.strip():  # the path "" is the current folder
            raise ValueError(f"is empty: give {EMPTY_PATH_MEANS[info.field_name]}")
        return value

    @field_validator("log_level", mode="before")
    @classmethod
    def _any_case(cls, level: Any) -> Any:
        return level.strip().lower() if isinstance(level, str) else level

    @field_validator("host")
    @classmethod
    def _host_given(cls, host: str) -> str:
        if not host.strip():  # the system would take it as every interface
            raise ValueError("is empty: give an address such as 127.0.0.1, or 0.0.0.0 to listen on every interface")
        return host

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _names_listed(cls, value: Any) -> Any:
        # A variable that is not a JSON list reaches here as its text: read it as names between commas.
        return value.split(",") if isinstance(value, str) else value

    @field_validator("allowed_hosts")
    @classmethod
    def _host_names(cls, names: list[str] | None) -> list[str] | None:
        if names is None:
            return None
        if not names:
            raise ValueError('is empty, which would refuse every request: list the server\'s names, or give ["*"] '
                             "for any")
        return [_host_name_given(name) for name in names]

    @field_validator("api_key")
    @classmethod
    def _not_blank(cls, key: SecretStr | None) -> SecretStr | None:
        if key is not None and not key.get_secret_value().strip():
            raise ValueError("is set but empty, which would refuse every dump: give the key, or unset the "
                             "variable to take dumps without one")
        return key

    def answered_hosts(self) -> frozenset[str] | None:
        """The names a request's Host header may give, or ``None`` for any (:attr:`allowed_hosts`)."""
        host = self.host.strip().lower()
        own = LOOPBACK_NAMES | ({host.strip("[]")} if _is_loopback(host) else set())
        if self.allowed_hosts is not None:
            return None if "*" in self.allowed_hosts else own | frozenset(self.allowed_hosts)
        return own if _is_loopback(host) else None

    def database_url(self) -> str:
        """A SQLAlchemy URL: ``db`` itself when it is one, else a SQLite file URL, ``~`` expanded and
        symbolic links resolved as far as they lead (a path that cannot be looked up, a loop of links
        say, is refused with the reason when the log is opened, :func:`burden.service.db.open_log`).

        Raises :class:`~burden.model.errors.BurdenError` for ``--db`` when the path starts with a
        ``~user`` that has no home folder here.
        """
        if "://" in self.db:
            return self.db
        try:
            path = Path(self.db).expanduser()
        except RuntimeError:  # "Could not determine home directory."
            user = Path(self.db).parts[0][1:]
            whose = f"a user {user}, and there is no such user here" if user else \
                "the user this runs as, which has none here (no HOME, nor an entry in the user database)"
            raise BurdenError("--db", f"{self.db} names the home folder of {whose}; give the full path "
                                      f"({DB_SETTING})") from None
        return f"sqlite:///{os.path.realpath(path)}"


LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
"""What a browser on the server itself sends in Host: always answered, since no other site's page can make
a browser send them (and the container's health check sends 127.0.0.1)."""


def _is_loopback(host: str) -> bool:
    try:
        return host == "localhost" or ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _host_name_given(name: str) -> str:
    """A name of :attr:`Settings.allowed_hosts` as the Host header gives it: lower case, an IPv6
    address without its brackets."""
    plain = name.strip().lower().rstrip(".")
    if plain == "*":
        return plain
    if plain.startswith("[") and plain.endswith("]"):
        plain = plain[1:-1]
    if not plain or any(c.isspace() or c in "/[]@,*" for c in plain):
        raise ValueError(f"holds {name!r}, which is not a host name or an address (e.g. burden-l2, 10.1.2.3)")
    if plain.count(":") == 1:
        raise ValueError(f"holds {name!r}: give the name without the port ({plain.split(':')[0]})")
    if ":" in plain:
        try:
            ipaddress.IPv6Address(plain)
        except ValueError:
            raise ValueError(f"holds {name!r}, which is neither a host name nor an IPv6 address") from None
    return plain


DB_SETTING = "--db or BURDEN_DB"


DB_EXAMPLES = ("give a SQLite file path, or a SQLAlchemy URL such as sqlite:////var/lib/burden/burden.db or "
               "postgresql+psycopg://user@host/burden (--db or BURDEN_DB)")


def database_problem(url: str) -> str | None:
    """Why SQLAlchemy cannot open the database at ``url`` in this environment, or ``None``.

    A URL it cannot read, a dialect it does not know, a driver module that is not installed: each
    is found before anything is opened. The reason never holds the URL's password.
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError) as exc:
        return f"is not a database URL that SQLAlchemy can read ({exc}); {DB_EXAMPLES}"
    shown = parsed.render_as_string(hide_password=True)
    try:
        dialect = parsed.get_dialect()
    except NoSuchModuleError:
        return (f"{shown} names the dialect {parsed.drivername!r}, which SQLAlchemy does not have "
                f"here; {DB_EXAMPLES}")
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        module = exc.name or str(exc)
        return (f"{shown} needs the Python module {module!r} (the driver of {parsed.drivername}), which is not "
                f"installed ({exc}): install it where burden runs, or give a SQLite file path (--db or BURDEN_DB)")
    return None


def unit_slip(field: str, text: str, whole: bool) -> str | None:
    """How to write the refused value ``text`` of the numeric setting ``field``: with a unit its own
    (``30s`` for a setting in ms: ``the setting is in ms: 30 s is 30000``), or a whole number written
    as a float (``1e6``: ``write it as the whole number 1000000``); ``None`` if it is neither."""
    match = WITH_UNIT.fullmatch(text)
    if match is None:
        return None
    number, unit = float(match[1]), match[2]
    if not unit:
        return f"write it as the whole number {int(number)}" if whole and number.is_integer() else None
    own, size, table = SETTING_UNITS.get(field, (None, None, {}))
    if unit.lower() not in table:
        return None
    value = number * table[unit.lower()] / size
    if not math.isfinite(value):
        return None
    written = f"{round(value)}" if whole else f"{value:g}"
    return f"the setting is in {own}: {match[1]} {unit} is {written}"


def nearest_setting(variable: str) -> str | None:
    """The setting's variable a misspelt ``BURDEN_*`` variable most likely means (``BURDEN_APIKEY``:
    ``BURDEN_API_KEY``), if one is close."""
    close = difflib.get_close_matches(variable.upper(), sorted(_known_variables()), n=1, cutoff=0.8)
    return close[0] if close else None


def _known_variables() -> set[str]:
    return {ENV_PREFIX + name.upper() for name in Settings.model_fields} | DEPLOYMENT_VARIABLES


def unknown_variables(environ=None) -> list[str]:
    """``BURDEN_*`` variables that name no setting and no deployment variable (a misspelt one must not go
    unnoticed)."""
    environ = os.environ if environ is None else environ
    known = _known_variables()
    return sorted(k for k in environ if k.upper().startswith(ENV_PREFIX) and k.upper() not in known)


@lru_cache(maxsize=1)
def settings() -> Settings:
    """The process's settings, read once from the environment."""
    return Settings()

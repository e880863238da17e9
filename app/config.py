"""The one settings object of the service, read once from `IRMKG_*` environment variables."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

PACKAGE_DIR = Path(__file__).resolve().parent


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="IRMKG_", extra="ignore")

    data_dir: Path = Field(default=Path("data"), description="Where the SQLite file and model artifacts live.")
    database_url: str | None = Field(default=None, description="SQLAlchemy URL; default: SQLite file in data_dir.")
    schema_path: Path = Field(default=PACKAGE_DIR / "kg" / "schemas" / "irmkg.toml")
    seed_path: Path = Field(default=PACKAGE_DIR / "kg" / "data" / "irmkg_seed.tsv")
    sqlite_busy_timeout_ms: int = 10_000

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'irmkg.sqlite3').resolve()}"


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()

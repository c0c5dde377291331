"""Robot configs (`robots/*.yaml`): their schema, where they are found, and where the
URDFs they name live (example-robot-data's share folder). See docs/robots.md."""

from __future__ import annotations

import importlib.metadata
import os
from functools import cache
from pathlib import Path

from pydantic import Field, model_validator

from wbqp.errors import RobotConfigError
from wbqp.schema import StrictModel, read_yaml, validate
from wbqp.types import FEET, LIMBS, FootName, LimbName


class LimbConfig(StrictModel):
    end_frame: str
    joints: list[str] = Field(min_length=1)


class SoleConfig(StrictModel):
    """Sole rectangle in the foot's end frame [m]; `z` is the sole plane's height there."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: float = 0.0

    @model_validator(mode="after")
    def _ordered(self) -> SoleConfig:
        if not (self.x[0] < self.x[1] and self.y[0] < self.y[1]):
            raise ValueError("x and y as [min, max] with min < max")
        return self


class NominalConfig(StrictModel):
    srdf_state: str | None = None
    joints: dict[str, float] = Field(default_factory=dict)


class RobotConfig(StrictModel):
    name: str
    urdf: str
    srdf: str | None = None
    body_frame: str
    limbs: dict[LimbName, LimbConfig]
    locked_joints: list[str] = Field(default_factory=list)
    body_joints: list[str] = Field(
        default_factory=list
    )  # in no limb: the QP moves them, FSEM holds them
    nominal: NominalConfig = NominalConfig()
    soles: dict[FootName, SoleConfig]

    @model_validator(mode="after")
    def _complete(self) -> RobotConfig:
        missing = [n for n in LIMBS if n not in self.limbs]
        if missing:
            raise ValueError(f"all four limbs {', '.join(LIMBS)}; missing {', '.join(missing)}")
        missing = [n for n in FEET if n not in self.soles]
        if missing:
            raise ValueError(f"a sole for each foot; missing {', '.join(missing)}")
        return self


@cache
def models_share() -> Path:
    """example-robot-data's share folder (its files are data only, no Python module)."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def robots_dir() -> Path:
    """Where robot configs live: `WBQP_ROBOTS`, else the checkout's or the wheel's robots/."""
    env = os.environ.get("WBQP_ROBOTS")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "robots", here / "_data" / "robots"):
        if candidate.is_dir():
            return candidate
    return here.parent / "robots"


def available_robots() -> list[str]:
    return sorted(p.stem for p in robots_dir().glob("*.yaml"))


def config_path(name: str) -> Path:
    """The config file of robot `name`, or `name` itself when it is a path to a YAML file."""
    if name.endswith((".yaml", ".yml")):
        return Path(name)
    return robots_dir() / f"{name}.yaml"


def load_config(path: Path) -> RobotConfig:
    return validate(RobotConfig, read_yaml(path, RobotConfigError), path, RobotConfigError)

"""The paper's three friction models: :class:`FrictionModel` and :data:`MODELS`, the one
list of them (the CLI's choices, the study's order, the figures' and viewer's legends).
Plain Python, so that ``cli.py`` stays light to import."""

from __future__ import annotations

from enum import Enum


class FrictionModel(str, Enum):
    """The paper's three friction models."""

    CM = "CM"  # complete: direction- and position-dependent
    SM = "SM"  # simplified: mean viscous, constant mean dry magnitude per axis
    NFM = "NFM"  # no dry friction: the SM viscous terms only

    @classmethod
    def parse(cls, value: "str | FrictionModel") -> "FrictionModel":
        try:
            return cls(str(value.value if isinstance(value, FrictionModel) else value).upper())
        except ValueError:
            raise ValueError(f"unknown friction model '{value}' (choose CM, SM or NFM)") from None


MODELS: tuple[str, ...] = tuple(m.value for m in FrictionModel)  # ("CM", "SM", "NFM"), in the paper's order

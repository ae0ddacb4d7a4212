"""Robot models: the linear Gaussian system of the deviation from a plan, one file each.

A model is registered as a :class:`ModelType`: its name, the scenario key
that holds its parameters (``noise`` for the paper's ground robot,
``system`` for a general linear model), their defaults, and a function
``build(plan, **parameters) -> LinearGaussianSystem``. A :class:`ModelSpec`
is a model with its parameter values, everything but the plan; the closed
loop around it is :func:`trajrisk.closed_loop.closed_loop_distribution`.

Adding a model is adding one file with one :func:`register_model` call, and
importing it below.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ..plans import Plan
from ..systems import LinearGaussianSystem

__all__ = ["ModelType", "ModelSpec", "MODELS", "REQUIRED", "register_model", "ground_robot", "linear_system",
           "double_integrator"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a parameter that has none.
REQUIRED = _Required()


@dataclass(frozen=True)
class ModelType:
    """A kind of robot model.

    Attributes
    ----------
    name : str
        The scenario file's ``model:`` value.
    section : str
        The scenario key whose mapping holds the parameters.
    defaults : mapping of str to value or None
        Parameter names and their defaults (:data:`REQUIRED` for none).
    build : callable(plan, **parameters) -> LinearGaussianSystem
    state_dim : callable(d) -> int, optional
        The state dimension n for a workspace of dimension d (plans may be
        given as waypoints when n = d); None when the state dimension comes
        from the parameters (plans given as states).
    description : str
    """

    name: str
    section: str
    defaults: Mapping[str, Any]
    build: Callable[..., LinearGaussianSystem]
    state_dim: Callable[[int], int] | None = None
    description: str = ""


MODELS: dict[str, ModelType] = {}


def register_model(model: ModelType, *, overwrite: bool = False) -> ModelType:
    """Register ``model`` under its name (refused if taken, unless ``overwrite``)."""
    if not isinstance(model, ModelType):
        raise ValueError(f"model: expected a ModelType, got {type(model).__name__}")
    if model.name in MODELS and not overwrite:
        raise ValueError(f"model: {model.name!r} is already registered (pass overwrite=True to replace it)")
    MODELS[model.name] = model
    return model


@dataclass(frozen=True, eq=False)
class ModelSpec:
    """A registered model and its parameter values: everything but the plan.

    Attributes
    ----------
    kind : str
        A name in :data:`MODELS`.
    parameters : mapping of str to value
        Missing parameters take the model's defaults.
    """

    kind: str = "ground_robot"
    parameters: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in MODELS:
            raise ValueError(f"model: unknown model {self.kind!r} (expected one of {', '.join(MODELS)})")
        spec = MODELS[self.kind]
        unknown = [k for k in self.parameters if k not in spec.defaults]
        if unknown:
            raise ValueError(f"{spec.section}.{unknown[0]}: unknown key (expected one of {', '.join(spec.defaults)})")
        full = {**spec.defaults, **self.parameters}
        missing = [k for k, v in full.items() if v is REQUIRED]
        if missing:
            raise ValueError(f"{spec.section}.{missing[0]}: missing")
        object.__setattr__(self, "parameters", full)

    @property
    def type(self) -> ModelType:
        return MODELS[self.kind]

    def system(self, plan: Plan) -> LinearGaussianSystem:
        """The model's system along ``plan``."""
        return self.type.build(plan, **self.parameters)


from .ground_robot import ground_robot  # noqa: E402  (the models register themselves on import)
from .linear import linear_system  # noqa: E402
from .double_integrator import double_integrator  # noqa: E402

"""Upper and lower bounds on P(union_t E_t) from p_t and p_st.

One pure function per bound, each registered in :data:`BOUNDS` with its kind
('upper' or 'lower') and the pair probabilities it needs ('p': none,
'consecutive': p_{t,t+1} only, 'all': every p_st). Adding a bound is adding
one decorated function (:func:`register`); evaluating it at the safe ends of
its inputs (:mod:`trajrisk.bounds.safe`) keeps it valid under the numerical
error of the event probabilities.

Notation (paper, Sec. II): n = T + 1 events, S1 = sum_t p_t,
S2 = sum_{s<t} p_st.

Modules: ``_registry`` (the registry and drivers), ``safe`` (safe inputs),
``upper`` (Boole, Kwerel, Kounias, Hunter, Hunter's chain), ``lower``
(Frechet, Bonferroni, Dawson-Sankoff, de Caen, Kuai-Alajaji-Takahara),
``third_order`` (the cherry-tree, four-event tree and window bounds, which
also read triple probabilities p_rst, ``EventProbabilities.triples``), ``entries``
(Kuai-Alajaji-Takahara on the entry events E_t and not E_{t-1}).
Hunter's bound is the best *tree* bound from p_t and p_st (Hunter 1976;
Worsley 1982); the sharpest bound from these numbers is the value of an
exponential-size linear program (Boole's problem, Prekopa 1988).
"""

from ._registry import BOUNDS, Bound, available_bounds, compute_bounds, default_bounds, is_certified, pairs_needed, register
from .upper import boole, hunter, hunter_chain, kounias, kwerel  # noqa: I001  (registration order: upper first)
from .lower import bonferroni, dawson_sankoff, de_caen, frechet, kuai_alajaji_takahara
from .third_order import cherry, tree4, window2
from .entries import kat_entries, window_lower1

__all__ = [
    "Bound",
    "BOUNDS",
    "register",
    "compute_bounds",
    "pairs_needed",
    "available_bounds",
    "default_bounds",
    "is_certified",
    "boole",
    "kwerel",
    "kounias",
    "hunter",
    "hunter_chain",
    "frechet",
    "bonferroni",
    "dawson_sankoff",
    "de_caen",
    "kuai_alajaji_takahara",
    "cherry",
    "tree4",
    "window2",
    "window_lower1",
    "kat_entries",
]

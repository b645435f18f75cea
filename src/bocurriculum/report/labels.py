"""Display names and orderings of schemes and evaluation sets, shared by tables and figures."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

from bocurriculum import config
from bocurriculum.families import EnvFamily, get_family

SCHEME_LABELS = config.SCHEME_LABELS
"""The report's name of every scheme (``bocurriculum.study.schemes`` says what each trains)."""
SCHEME_ORDER = config.SCHEME_NAMES


_FAMILY: list[EnvFamily] = []


@contextlib.contextmanager
def family_of_report(family: EnvFamily) -> Iterator[None]:
    """Within this block the labels name ``family``'s sets (the report of a study sets its
    family here once instead of passing it to every table and figure)."""
    _FAMILY.append(family)
    try:
        yield
    finally:
        _FAMILY.pop()


def report_family() -> EnvFamily:
    """The family of the report being built (CarRacing outside :func:`family_of_report`)."""
    return _FAMILY[-1] if _FAMILY else get_family()


GENERIC_WORDS: dict[str, object] = {
    "reference": "",
    "curricula_title": "Curricula",
    "paper_curricula": False,
    "symbols": None,
    "same_episodes": "the same test episodes",
    "episode_key": "seed and ψ",
    "video_caption": "The BO agent on a hard test episode.",
    "figure_numbers": {},
}
"""The report's words where a family's report hook gives none (every family but CarRacing):
``reference`` (the work the report follows, empty: none), ``curricula_title``,
``paper_curricula`` (the curricula table shows a paper's ranges beside this run's),
``symbols`` (ψ's parameters as captions write them; None: the family's parameter names),
``same_episodes`` (what paired schemes were tested on), ``episode_key`` (what makes two test
episodes the same one), ``video_caption`` and ``figure_numbers`` (``{figure: (its name, its
caption's prefix)}``, the figures a paper numbers)."""


def report_words(name: str):
    """The report family's word for ``name`` (a key of :data:`GENERIC_WORDS`): its report
    hook's attribute of that name, else the generic one (``symbols``: ``[its parameter
    names]``)."""
    family = report_family()
    hook = family.report_hook()
    value = getattr(hook, name, GENERIC_WORDS[name]) if hook is not None else GENERIC_WORDS[name]
    if name == "symbols" and value is None:
        return "[" + ", ".join(family.param_names) + "]"
    return value


def set_roles(setting: str) -> dict[str, str]:
    """Names of the evaluation sets of a setting by role: ``easy``, ``hard``, ``bucket1..5``.

    Uses the report family's ``setting_sets`` (CarRacing: ``kappa_hard`` for its kappa-only
    setting, ...); the generic names ``easy``, ``hard``, ``bucketN`` are accepted for every setting.
    """
    roles = {"easy": "easy", "hard": "hard", **{f"bucket{i}": f"bucket{i}" for i in range(1, 6)}}
    known = report_family().setting_sets.get(setting)
    if known is not None:
        roles[known.easy] = "easy"
        roles[known.hard] = "hard"
        for i, name in enumerate(known.buckets):
            roles[name] = f"bucket{i + 1}"
    return roles


def set_role(set_name: str, setting: str) -> str | None:
    """The role (``easy``, ``hard``, ``bucketN``) of a set name in a setting, or None."""
    return set_roles(setting).get(set_name)


def set_label(set_name: str, setting: str = "both") -> str:
    """Display name of an evaluation set: ``Easy``, ``Hard``, ``Hard (stochastic policy)``,
    ``Level 3 [0.51, 0.09]``."""
    if set_name.endswith("_stochastic"):
        return f"{set_label(set_name[: -len('_stochastic')], setting)} (stochastic policy)"
    role = set_role(set_name, setting)
    if role in ("easy", "hard"):
        return role.capitalize()
    if role is not None and role.startswith("bucket"):
        # generic labels (bucket3) stand for the setting's own set (kappa_bucket3, ...)
        actual = {r: n for n, r in set_roles(setting).items()}.get(role, set_name)
        sets = report_family().eval_sets
        params = sets[actual].params[0] if actual in sets else None
        psi = f" [{', '.join(f'{v:.2f}' for v in params)}]" if params else ""
        return f"Level {role[len('bucket'):]}{psi}"
    return set_name


def bucket_names(names: Sequence[str], setting: str = "both") -> list[str]:
    """The difficulty-bucket sets among ``names``, from easiest to hardest."""
    roles = set_roles(setting)
    found = [(roles[n], n) for n in names if roles.get(n, "").startswith("bucket")]
    return [n for _, n in sorted(found)]


def set_rank(set_name: str, setting: str) -> tuple[int, int, str]:
    """Sort key of sets in Table I: easy, hard (its stochastic variant next), others."""
    base = set_name.removesuffix("_stochastic")
    rank = {"easy": 0, "hard": 1}.get(set_role(base, setting) or "", 2)
    return (rank, int(set_name != base), set_name)


def scheme_rank(scheme: str) -> int:
    """Sort key of schemes: the paper's order (default, manual, BO), then the other baselines
    (:data:`SCHEME_ORDER`), unknown ones last."""
    return SCHEME_ORDER.index(scheme) if scheme in SCHEME_ORDER else len(SCHEME_ORDER)


def fmt_signed(value: float, digits: int = 1) -> str:
    """``+12.3`` / ``-4.0``."""
    return f"{value:+.{digits}f}"

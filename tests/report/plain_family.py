"""CarRacing's family under another name, without its report hook and with plain parameter
descriptions: the report of a study of it is the one any family without a hook gets (the
synthetic study's files load as they are)."""

from __future__ import annotations

import dataclasses

from bocurriculum.families.carracing import FAMILY as CR

FAMILY = dataclasses.replace(
    CR, name="plain", description="a family without a report hook", report=None,
    params=tuple(dataclasses.replace(p, description=f"the {p.name} knob") for p in CR.params))

"""A verified reward artefact read otherwise than it was trained: another form, normalisation mode or an actor.

:func:`~torchrl_irl.rewards.artefact.load_reward` rebuilds the trained transform and checks it against the stored
probe; when the caller asks for more (``LearnedReward.from_run(form=..., normalize=..., actor=...)``) it is read here
as that: AIRL's reward network as its unshaped ``g`` or its ``f``, a discriminator as any function of its logit
(``gail``, ``log_d``, ``f``), or the trained form with other normalisation statistics. :data:`OTHER_FORMS` lists what
each builder's network can give besides its trained form.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

from tensordict.nn import TensorDictModuleBase

from torchrl_irl.rewards.artefact_checks import load_checked_stats
from torchrl_irl.rewards.inputs import inputs_view, nested_key
from torchrl_irl.rewards.networks import LOGITS_KEY

R = TypeVar("R")

__all__ = ["OTHER_FORMS", "normalisation_text", "read_as_requested"]

#: Forms each builder's network can be read as (``from_run(form=...)``), besides the trained one.
OTHER_FORMS = {"AIRLRewardNet": ("airl", "f", "g"), "make_discriminator": ("gail", "log_d", "f")}


def normalisation_text(reward: Any, *, trained_statistics: bool) -> str:
    """How the loaded transform's values are normalised, for its ``description``."""
    if reward.normalize == "none":
        text = "values not normalised"
    else:
        formula = "(r − μ)/σ" if reward.normalize == "standard" else "r/σ"
        what = "standardised" if reward.normalize == "standard" else "scaled"
        if trained_statistics:
            sigma = float(reward.reward_var.sqrt().clamp_min(1e-8))
            stats = f"μ={float(reward.reward_mean):.4g}, " if reward.normalize == "standard" else ""
            text = f"values {what}, {formula} with the run's frozen statistics ({stats}σ={sigma:.4g})"
        else:
            text = f"values {what}, {formula} with running statistics that start afresh (freeze() stops them)"
    if reward.clip is not None:
        text += f", clipped to [−{reward.clip:g}, {reward.clip:g}]"
    return text


def read_as_requested(
    base: Any,
    network: TensorDictModuleBase,
    spec: dict[str, Any],
    state: dict[str, Any],
    state_file: Path,
    reward_cls: type[R],
    *,
    form: str,
    normalize: str,
    actor: TensorDictModuleBase | None,
) -> R:
    """The verified trained transform ``base`` read as another form, normalisation mode or with an actor."""
    trained, builder = spec["form"], spec["network"]["builder"]
    in_key, view, absorbing = nested_key(spec["in_key"]), base.reward_network, base.absorbing
    if form == trained:
        pass
    elif builder == "AIRLRewardNet" and form in ("g", "f"):
        view = inputs_view(network, spec, state, g_only=form == "g")
        in_key, absorbing = (view.out_keys[0] if form == "g" else None), None
    elif builder == "make_discriminator" and {form, trained} <= {"gail", "log_d", "f"}:
        in_key = LOGITS_KEY  # every one a function of the logit (f: the logit itself, DAC's)
    else:
        raise ValueError(
            f"form={form!r}: the exported {builder} was trained with form {trained!r}; it can give "
            f"{OTHER_FORMS.get(builder, (trained,))}."
        )
    out = reward_cls(
        view,
        form=form,
        in_key=in_key,
        actor=actor if form == "airl" else None,
        log_prob_key=base.log_prob_key,
        normalize=normalize,
        clip=spec["clip"],
        absorbing=absorbing,
    )
    if form == trained:
        stats = state["transform"]
        same = normalize == spec["normalize"]
        if not same:
            stats = {k: v for k, v in stats.items() if not k.startswith("reward_") and k != "frozen"}
        load_checked_stats(out, stats, state_file, strict=same)
        out.freeze()
    else:
        if out.absorbing is not None:  # the counts describe the demos and the agent, whatever the form
            prefix = "absorbing."
            counts = {k[len(prefix) :]: v for k, v in state["transform"].items() if k.startswith(prefix)}
            load_checked_stats(out.absorbing, counts, state_file)
    return out

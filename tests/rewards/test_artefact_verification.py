"""A reward artefact is verified like a checkpoint: manifest, bounded sizes, shapes, pickle-free, probe recomputed.

Each bad input gives one ``ValueError`` (:class:`~torchrl_irl.integrity.IntegrityError`) naming the file; most
tests rewrite ``integrity.json`` after the damage, so that the checks *behind* the manifest are what refuses it
(a hand edit, or someone who rewrites the manifest too).
"""

from __future__ import annotations

import json
import logging
import pathlib
import shutil

import pytest
import torch

from tests.recipes.conftest import load_recipe
from torchrl_irl.envs import NORM_KEY, ObsNormStats
from torchrl_irl.integrity import MANIFEST_FILE, IntegrityError, file_sha256, write_manifest
from torchrl_irl.rewards import artefact
from torchrl_irl.rewards.artefact import (
    BUILDERS,
    build_reward_network,
    export_reward,
    load_reward,
    read_reward,
    reward_network_spec,
)
from torchrl_irl.rewards.transform import LearnedReward

RAW_ERRORS = ("Re-running", "weights_only=False", "Traceback")  # torch's hint to run the payload, a raw dump


def _export(demos, directory, *, seed=0, hidden=(16,)):
    torch.manual_seed(seed)
    spec = reward_network_spec("make_discriminator", 3, 1, hidden_sizes=list(hidden), observation_key=NORM_KEY)
    disc = build_reward_network(spec)
    norm = ObsNormStats.from_observations(demos["observation"])
    reward = LearnedReward(disc, form="gail", normalize="standard", clip=5.0)
    reward.compute_reward(norm.apply(demos.clone()))  # moves the running statistics off their start
    probe = demos[::7].clone()
    export_reward(directory, reward, network_spec=spec, description=f"GAIL seed {seed}", obs_norm=norm, probe=probe)
    return reward.freeze(), norm, probe


@pytest.fixture()
def art(demos, tmp_path):
    _export(demos, tmp_path / "run" / "reward")
    return tmp_path / "run" / "reward"


def _refused(path, *files: str, match: str | None = None) -> IntegrityError:
    """from_run refuses ``path`` with one IntegrityError naming each of ``files`` and none of the raw errors."""
    with pytest.raises(ValueError) as info:
        LearnedReward.from_run(path)
    err = info.value
    assert isinstance(err, IntegrityError), repr(err)
    text = str(err)
    for name in files:
        assert name in text, text
    assert not any(raw in text for raw in RAW_ERRORS), text
    assert "\n" not in text  # one line
    if match is not None:
        assert match in text, text
    return err


def _edit_spec(art, **changes):
    spec = json.loads((art / "reward.json").read_text())
    spec.update(changes)
    (art / "reward.json").write_text(json.dumps(spec))
    write_manifest(art)


def test_round_trip_writes_and_checks_a_manifest(demos, art):
    manifest = json.loads((art / MANIFEST_FILE).read_text())["files"]
    assert set(manifest) == {"reward.json", "reward.pt"}
    for name, entry in manifest.items():
        assert entry == {"size": (art / name).stat().st_size, "sha256": file_sha256(art / name)}
    spec, state = read_reward(art.parent)
    assert (
        spec["format_version"] == artefact.FORMAT_VERSION
        and spec["probe"]["count"] == state["probe"]["reward"].shape[0]
    )
    assert torch.equal(torch.tensor(spec["probe"]["reward"]).reshape(-1, 1), state["probe"]["reward"])
    loaded = LearnedReward.from_run(art.parent)
    reward, norm, probe = _export(demos, art.parent / "again")  # the same seed: the same trained transform
    assert torch.equal(loaded.compute_reward(probe), reward.compute_reward(norm.apply(probe.clone())))


def test_description_says_how_values_are_normalised(art):
    trained = LearnedReward.from_run(art)
    assert "values standardised, (r − μ)/σ with the run's frozen statistics (μ=" in trained.description
    assert trained.description.endswith("clipped to [−5, 5]")
    raw = LearnedReward.from_run(art, normalize="none")
    assert raw.description.endswith("values not normalised, clipped to [−5, 5]")
    logit = LearnedReward.from_run(art, form="f")
    assert "read as form 'f' (trained 'gail')" in logit.description and "start afresh" in logit.description


def test_manifest_catches_an_altered_or_truncated_file(art):
    data = bytearray((art / "reward.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte, same size
    (art / "reward.pt").write_bytes(bytes(data))
    _refused(art, "reward.pt", match="SHA-256 differs")
    (art / "reward.json").write_text((art / "reward.json").read_text()[:-10])
    _refused(art, "reward.json", match="truncated")


def _truncate(f: pathlib.Path) -> None:
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


BAD_FILES = {
    "reward.pt truncated": ("reward.pt", _truncate, "not a readable torch.save file"),
    "reward.pt empty": ("reward.pt", lambda f: f.write_bytes(b""), "not a readable torch.save file"),
    "reward.pt garbage": ("reward.pt", lambda f: f.write_bytes(bytes(range(256)) * 8), "reward.pt"),
    "reward.pt of other objects": ("reward.pt", lambda f: torch.save({"x": 1}, f), "missing entries ['network'"),
    "reward.pt without probe": (
        "reward.pt",
        lambda f: torch.save({k: v for k, v in torch.load(f, weights_only=True).items() if k != "probe"}, f),
        "no 'probe'",
    ),
    "reward.json truncated": ("reward.json", _truncate, "not valid JSON"),
    "reward.json garbage": ("reward.json", lambda f: f.write_bytes(b"\x00\x01garbage{{"), "not valid JSON"),
    "reward.json not UTF-8": ("reward.json", lambda f: f.write_bytes(b'{"form": "\xff\xfe"}'), "not valid JSON"),
    "reward.json an array": ("reward.json", lambda f: f.write_text("[1, 2]"), "expected a JSON object"),
    "integrity.json garbage": (MANIFEST_FILE, lambda f: f.write_bytes(b"\xff\x00"), "not valid JSON"),
    "integrity.json an array": (MANIFEST_FILE, lambda f: f.write_text("[]"), "expected format"),
    "integrity.json bad entries": (
        MANIFEST_FILE,
        lambda f: f.write_text(json.dumps({"format": "torchrl_irl.integrity", "files": {"reward.pt": 3}})),
        "expected format",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_every_malformed_file_is_one_error_naming_it(art, case):
    name, damage, match = BAD_FILES[case]
    damage(art / name)
    if name != MANIFEST_FILE:
        write_manifest(art)  # the manifest agrees: what refuses the file is the check behind it
    _refused(art, name, match=match)


SPEC_EDITS = {
    "missing network": (lambda s: s.pop("network"), "missing key 'network'"),
    "missing probe": (lambda s: s.pop("probe"), "missing key 'probe'"),
    "normalize a number": (lambda s: s.update(normalize=3), "'normalize': expected string, got integer"),
    "frames a boolean": (lambda s: s.update(frames=True), "'frames': expected integer or null, got boolean"),
    "in_key a number": (lambda s: s.update(in_key=5), "'in_key': expected string or array"),
    "network a string": (lambda s: s.update(network="make_discriminator"), "'network': expected object"),
    "args an object": (lambda s: s["network"].update(args={"a": 1}), "expected 'args' an array"),
    "unknown builder": (lambda s: s["network"].update(builder="os.system"), "builder 'os.system' is not one of"),
    "unknown form": (lambda s: s.update(form="sum"), "form: expected one of"),
    "negative clip": (lambda s: s.update(clip=-1.0), "clip: expected a positive finite bound"),
    "probe values short": (lambda s: s["probe"].update(reward=[0.5]), "probe.reward: expected"),
    "future version": (lambda s: s.update(format_version=99), "format_version 99"),
    "unknown key": (lambda s: s.update(hidden_sizes=[30000]), "unknown keys ['hidden_sizes']"),
    "absorbing horizon a string": (
        lambda s: s.update(absorbing={"horizon": "200", "discount": 0.99, "agent_decay": 0.9}),
        "absorbing: expected horizon an integer",
    ),
}


@pytest.mark.parametrize("case", sorted(SPEC_EDITS))
def test_missing_keys_and_wrong_types_in_reward_json(art, case):
    edit, match = SPEC_EDITS[case]
    spec = json.loads((art / "reward.json").read_text())
    edit(spec)
    (art / "reward.json").write_text(json.dumps(spec))
    write_manifest(art)
    _refused(art, "reward.json", match=match)


class _Payload:
    """Unpickling this creates ``marker`` (``pathlib.Path.touch``): proof that pickled code ran."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return pathlib.Path.touch, (self.marker,)


@pytest.mark.parametrize("force_unsafe", [False, True], ids=["default", "TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1"])
def test_planted_pickle_never_runs(art, tmp_path, monkeypatch, force_unsafe):
    if force_unsafe:
        monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")
    marker = tmp_path / "marker"
    state = torch.load(art / "reward.pt", weights_only=True)
    state["network"] = _Payload(marker)
    torch.save(state, art / "reward.pt")
    write_manifest(art)  # the planter rewrote the manifest too
    err = _refused(art, "reward.pt", match="pickled objects")
    assert err.__cause__ is None and err.__suppress_context__  # torch's hint is not chained either
    # an artefact of format_version 1 (no manifest) is screened the same way
    (art / MANIFEST_FILE).unlink()
    _edit_spec(art, format_version=1)
    (art / MANIFEST_FILE).unlink()
    _refused(art, "reward.pt", match="pickled objects")
    # an extra file beside a manifest that does not list it is refused before anything is read
    write_manifest(art)
    torch.save(state, art / "payload.pt")
    _refused(art, "payload.pt", match="not in integrity.json")
    assert not marker.exists()
    # the payload is live: loading it unsafely is what would have created the marker
    monkeypatch.delenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", raising=False)
    torch.load(art / "payload.pt", weights_only=False)
    assert marker.exists()


def test_another_seeds_reward_pt_is_refused(demos, tmp_path):
    """The issue's swap: seed 1's reward.pt copied over seed 0's. Caught by the manifest, and with the manifest
    rewritten by the probe that reward.json records."""
    a, b = tmp_path / "seed0" / "reward", tmp_path / "seed1" / "reward"
    _export(demos, a, seed=0)
    _export(demos, b, seed=1)
    td = _probe(a)
    values = [LearnedReward.from_run(d).compute_reward(td) for d in (a, b)]
    assert not torch.allclose(values[0], values[1], rtol=artefact.PROBE_RTOL, atol=artefact.PROBE_ATOL)
    shutil.copyfile(b / "reward.pt", a / "reward.pt")
    _refused(a, "reward.pt", match="SHA-256 differs")
    write_manifest(a)
    _refused(a, "reward.pt", match="does not reproduce the probe rewards reward.json records")


def test_reward_transfer_refuses_another_seeds_reward_pt(demos, tmp_path):
    """The issue's end-to-end case: recipes/reward_transfer used to train on the swapped file (exit 0)."""
    a, b = tmp_path / "seed0" / "reward", tmp_path / "seed1" / "reward"
    _export(demos, a, seed=0)
    _export(demos, b, seed=1)
    shutil.copyfile(b / "reward.pt", a / "reward.pt")
    write_manifest(a)
    with pytest.raises(IntegrityError, match=r"reward\.pt: its network does not reproduce"):
        load_recipe("reward_transfer").main([f"reward_from={a.parent}", "progress=false", f"log_dir={tmp_path}"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seed0", "seed1"]  # refused before any run dir


def _probe(directory):
    td, _ = artefact.probe_transitions(read_reward(directory)[1])
    return td


def test_altered_weights_are_refused_by_the_probe(art):
    state = torch.load(art / "reward.pt", weights_only=True)
    name = next(iter(state["network"]))
    state["network"][name] = state["network"][name] + 0.5
    torch.save(state, art / "reward.pt")
    write_manifest(art)
    _refused(art, "reward.pt", match="does not reproduce")


def _spy(monkeypatch, builder="make_discriminator"):
    """Record the default device each call of ``builder`` runs under (meta: nothing allocated)."""
    calls: list[torch.device] = []
    real = BUILDERS[builder]

    def spy(*args, **kwargs):
        calls.append(torch.get_default_device())
        return real(*args, **kwargs)

    monkeypatch.setitem(BUILDERS, builder, spy)
    return calls


def test_sizes_are_bounded_before_anything_is_built(art, monkeypatch):
    calls = _spy(monkeypatch)
    spec = json.loads((art / "reward.json").read_text())
    # the 3.6 GB: refused from the JSON alone, the builder is never called
    spec["network"]["kwargs"]["hidden_sizes"] = [30000, 30000]
    (art / "reward.json").write_text(json.dumps(spec))
    write_manifest(art)
    _refused(art, "reward.json", match="layer width 30000 is outside [1, 16384]")
    spec["network"]["args"] = [10**12, 1]
    spec["network"]["kwargs"]["hidden_sizes"] = [16]
    (art / "reward.json").write_text(json.dumps(spec))
    write_manifest(art)
    _refused(art, "reward.json", match="size 1000000000000 is outside")
    assert calls == []
    # widths within bounds but 256 M parameters in all: counted on the meta device, refused before a real build
    spec["network"]["args"] = [3, 1]
    spec["network"]["kwargs"]["hidden_sizes"] = [16000, 16000]
    (art / "reward.json").write_text(json.dumps(spec))
    write_manifest(art)
    _refused(art, "reward.json", match="256,112,001 parameters, above the 33,554,432")
    assert calls and all(device.type == "meta" for device in calls)


def test_tensor_shapes_are_checked_against_reward_json_before_loading(art, monkeypatch):
    calls = _spy(monkeypatch)
    spec = json.loads((art / "reward.json").read_text())
    spec["network"]["kwargs"]["hidden_sizes"] = [32]  # reward.pt holds a 16-wide network
    (art / "reward.json").write_text(json.dumps(spec))
    write_manifest(art)
    _refused(art, "reward.pt", match="expects torch.float32 (32, 4)")
    assert calls and all(device.type == "meta" for device in calls)


def test_file_sizes_are_bounded_before_reading(art, monkeypatch):
    monkeypatch.setattr(artefact, "MAX_STATE_BYTES", 1000)
    _refused(art, "reward.pt", match="above the 1000")


def test_format_version_1_loads_unverified_with_a_warning_and_is_still_probe_checked(art, caplog):
    spec = json.loads((art / "reward.json").read_text())
    spec.pop("probe")
    (art / "reward.json").write_text(json.dumps({**spec, "format_version": 1}))
    (art / MANIFEST_FILE).unlink()
    with caplog.at_level(logging.WARNING, logger="torchrl_irl.rewards.artefact"):
        loaded = LearnedReward.from_run(art)
    assert any("unverified" in r.getMessage() for r in caplog.records)
    td, values = artefact.probe_transitions(read_reward(art)[1])
    assert torch.equal(loaded.compute_reward(td), values)
    state = torch.load(art / "reward.pt", weights_only=True)
    name = next(iter(state["network"]))
    state["network"][name] = state["network"][name] * 2
    torch.save(state, art / "reward.pt")
    _refused(art, "reward.pt", match="reward.pt's stored probe rewards")


def test_a_current_artefact_without_its_manifest_is_refused(art):
    (art / MANIFEST_FILE).unlink()
    _refused(art, MANIFEST_FILE, match="so it was removed")


def test_load_reward_is_what_from_run_returns(art):
    a, b = LearnedReward.from_run(art), load_reward(art, LearnedReward)
    assert type(b) is LearnedReward and a.description == b.description
    td = _probe(art)
    assert torch.equal(a.compute_reward(td), b.compute_reward(td))

import json
import logging
import os

import numpy as np
import pytest
import torch

from dpa_learner.anchor_store import AnchorStore, AnchorStoreError
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import PolicySnapshot

OBS = torch.as_tensor(np.random.default_rng(0).normal(size=(16, 17)), dtype=torch.float32)


def snapshot(seed: int) -> PolicySnapshot:
    policy = ActorCritic(17, 6, seed=seed)
    policy.obs_normalizer.update(OBS * (seed + 1))
    return PolicySnapshot(policy)


def same_policy(a: PolicySnapshot, b: PolicySnapshot) -> bool:
    return all(torch.equal(v, b.state_dict()[k]) for k, v in a.state_dict().items())


def test_round_trip(tmp_path):
    store = AnchorStore(tmp_path / "anchors")
    original = snapshot(1)
    entry = store.add(original, "vanilla", env_steps=1000, score=12.5)
    assert (entry.task, entry.env_steps, entry.score) == ("vanilla", 1000, 12.5)
    loaded = store.get(entry.id)
    assert same_policy(loaded, original)
    assert torch.equal(loaded.distribution(OBS).mean, original.distribution(OBS).mean)
    assert store.list() == [entry] and store.best("vanilla") == entry and store.best("bigleg") is None
    # Only finished files remain: no temporary file is left behind.
    assert sorted(p.name for p in (tmp_path / "anchors").iterdir()) == sorted([entry.file, "index.json"])


def test_bounded_per_task_keeping_the_best(tmp_path):
    store = AnchorStore(tmp_path, max_per_task=2)
    low, high, mid = (store.add(snapshot(i), "vanilla", i, score) for i, score in enumerate((1.0, 3.0, 2.0)))
    other = store.add(snapshot(9), "bigleg", 9, 0.0)
    assert {e.id for e in store.list("vanilla")} == {high.id, mid.id}
    assert not (tmp_path / low.file).exists()  # the dropped anchor's weights are gone
    assert store.add(snapshot(5), "vanilla", 5, 0.5) is None  # worse than everything kept
    assert store.best("vanilla") == high and store.list("bigleg") == [other]


def test_store_survives_reopening(tmp_path):
    store = AnchorStore(tmp_path)
    entries = [store.add(snapshot(i), "vanilla" if i % 2 else "bigleg", 100 * i, float(i)) for i in range(3)]
    reopened = AnchorStore(tmp_path)
    assert reopened.list() == entries
    assert same_policy(reopened.get(entries[2].id), snapshot(2))
    new = reopened.add(snapshot(3), "vanilla", 300, 3.0)
    assert new.id not in {e.id for e in entries}


def test_pin_persists_and_the_pinned_anchor_is_never_dropped(tmp_path):
    store = AnchorStore(tmp_path, max_per_task=1)
    worst = store.add(snapshot(0), "vanilla", 0, -5.0)
    store.pin(worst.id)
    assert AnchorStore(tmp_path, max_per_task=1).pinned == worst
    # The task is full and its only anchor pinned: a better one cannot push it out.
    assert store.add(snapshot(1), "vanilla", 1, 100.0) is None
    store.unpin()
    assert AnchorStore(tmp_path).pinned is None
    with pytest.raises(KeyError, match="no anchor 'nope'"):
        store.pin("nope")


def test_corrupt_or_missing_weight_file_is_a_clear_error_and_others_still_load(tmp_path, caplog):
    store = AnchorStore(tmp_path)
    good, corrupt, missing = (store.add(snapshot(i), "vanilla", i, float(i)) for i in range(3))
    (tmp_path / corrupt.file).write_bytes(b"this is not a torch file")
    (tmp_path / missing.file).unlink()

    with pytest.raises(AnchorStoreError, match=corrupt.file) as err:
        store.get(corrupt.id)
    assert (
        err.value.file == str(tmp_path / corrupt.file) and "is not an anchor weight file" in err.value.reason
    )
    with pytest.raises(AnchorStoreError, match="missing"):
        store.get(missing.id)
    assert same_policy(store.get(good.id), snapshot(0))
    with caplog.at_level(logging.ERROR):
        assert list(store.snapshots()) == [good.id]
    assert corrupt.id in caplog.text and missing.id in caplog.text


def test_weight_file_with_the_wrong_tensors_is_a_clear_error(tmp_path):
    store = AnchorStore(tmp_path)
    entry = store.add(snapshot(0), "vanilla", 0, 0.0)
    torch.save({"actor_mean.0.weight": torch.zeros(3, 3)}, tmp_path / entry.file)
    with pytest.raises(AnchorStoreError, match="do not make a policy"):
        store.get(entry.id)


class RunsCodeWhenUnpickled:
    """A pickle payload: unpickling it calls os.makedirs(marker), i.e. runs code."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.makedirs, (self.marker,)


def test_a_pickle_payload_is_refused_and_never_runs(tmp_path):
    store = AnchorStore(tmp_path / "anchors")
    entry = store.add(snapshot(0), "vanilla", 0, 0.0)
    marker = tmp_path / "code-ran"
    torch.save({"actor_log_std": RunsCodeWhenUnpickled(str(marker))}, tmp_path / "anchors" / entry.file)
    with pytest.raises(AnchorStoreError, match="is not an anchor weight file") as err:
        store.get(entry.id)
    assert not marker.exists() and "weights_only" not in str(err.value)


def test_a_corrupt_index_falls_back_to_the_one_before_and_says_what_it_lost(tmp_path, caplog):
    store = AnchorStore(tmp_path)
    first = store.add(snapshot(0), "vanilla", 0, 1.0)
    second = store.add(snapshot(1), "vanilla", 10, 2.0)  # index.prev.json: the first alone
    cut = (tmp_path / "index.json").read_bytes()[:40]
    (tmp_path / "index.json").write_bytes(cut)

    with caplog.at_level(logging.WARNING):
        reopened = AnchorStore(tmp_path)
    (line,) = [r.getMessage() for r in caplog.records]
    assert "index.json is not an anchor index: not JSON" in line and "went back to index.prev.json" in line
    assert (tmp_path / "index.json.unreadable").read_bytes() == cut  # kept for a human to look at
    assert reopened.list() == [first] and (tmp_path / second.file).exists()
    third = reopened.add(snapshot(2), "vanilla", 20, 3.0)
    assert third.id != second.id  # the number of the stray file is not given again
    assert AnchorStore(tmp_path).list() == [first, third]


def test_an_index_with_no_usable_one_before_is_refused_and_left_as_it_is(tmp_path):
    store = AnchorStore(tmp_path)
    store.add(snapshot(0), "vanilla", 0, 1.0)  # one write: no index.prev.json yet
    index = json.loads((tmp_path / "index.json").read_text())
    index["anchors"][0]["file"] = "../elsewhere.pt"  # an index cannot point outside its folder
    (tmp_path / "index.json").write_text(json.dumps(index))
    before = sorted((p.name, p.read_bytes()) for p in tmp_path.iterdir())
    with pytest.raises(AnchorStoreError, match="not a plain file name.*and index.prev.json is missing"):
        AnchorStore(tmp_path)
    assert sorted((p.name, p.read_bytes()) for p in tmp_path.iterdir()) == before


def test_restoring_an_export_brings_back_dropped_anchors_and_removes_later_ones(tmp_path):
    store = AnchorStore(tmp_path, max_per_task=2)
    kept = [store.add(snapshot(i), "vanilla", i, float(i)) for i in range(2)]
    exported = store.export()
    later = store.add(snapshot(7), "vanilla", 7, 9.0)  # drops kept[0], whose file goes
    assert not (tmp_path / kept[0].file).exists()
    store.restore(exported)
    assert store.list() == kept and not (tmp_path / later.file).exists()
    assert same_policy(store.get(kept[0].id), snapshot(0))
    assert store.add(snapshot(8), "vanilla", 8, 5.0).id == later.id  # numbering restored too
    assert AnchorStore(tmp_path).list() == store.list()  # and it is on disk
    with pytest.raises(ValueError):
        store.restore({"index": "{}", "weights": {}})

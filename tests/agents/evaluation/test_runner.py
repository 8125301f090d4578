from __future__ import annotations

import pytest

from agents.evaluation.runner import (
    EpisodeRecord,
    EvalResults,
    PolicyEvalConfig,
    _mapper_sha256,
    merge_results,
)
from gpocc_env.core.files import sha256_of


def _results(path, agent: str, digest: str | None) -> EvalResults:
    config = PolicyEvalConfig(mapper="gpocc", mapper_checkpoint=str(path), episodes=1, scenes=1)
    record = EpisodeRecord(agent, 0, "proc-val-00000", 0, area_m2=[0.0, 1.0], ratio=[0.0, 0.1])
    return EvalResults(config, [agent], [record], digest)


def test_the_evaluation_names_the_learned_mappers_checkpoint_by_its_bytes(tmp_path):
    ckpt = tmp_path / "model.pt"
    ckpt.write_bytes(b"weights")
    config = PolicyEvalConfig(mapper="gpocc", mapper_checkpoint=str(ckpt))
    assert _mapper_sha256(config) == sha256_of(ckpt) != sha256_of(__file__)
    assert _mapper_sha256(PolicyEvalConfig()) is None  # the oracle reads no checkpoint
    results = _results(ckpt, "random", _mapper_sha256(config))
    results.save_json(tmp_path / "results.json")
    assert EvalResults.load_json(tmp_path / "results.json").mapper_sha256 == sha256_of(ckpt)


def test_merging_compares_the_mapper_checkpoints_bytes_not_their_paths(tmp_path):
    a, b, c = tmp_path / "a.pt", tmp_path / "copy_of_a.pt", tmp_path / "c.pt"
    a.write_bytes(b"weights")
    b.write_bytes(b"weights")
    c.write_bytes(b"other weights")
    # the same file under two paths merges, and keeps the digest
    merged = merge_results([_results(a, "random", sha256_of(a)), _results(b, "frontier", sha256_of(b))])
    assert merged.agents == ["random", "frontier"] and merged.mapper_sha256 == sha256_of(a)
    # two files (e.g. a shipped checkpoint replaced by a later commit) are refused, naming both
    with pytest.raises(ValueError, match="different mapper checkpoints"):
        merge_results([_results(a, "random", sha256_of(a)), _results(a, "frontier", sha256_of(c))])
    # results written before the digest was recorded: the paths decide, as before
    with pytest.raises(ValueError, match=r"differs from the first in \['mapper_checkpoint'\]"):
        merge_results([_results(a, "random", None), _results(b, "frontier", sha256_of(b))])
    old = merge_results([_results(a, "random", None), _results(a, "frontier", sha256_of(a))])
    assert old.mapper_sha256 is None

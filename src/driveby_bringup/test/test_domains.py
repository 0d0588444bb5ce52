"""Domain ids for parallel runs: each shard of processes draws from its own ids."""
import pytest

from driveby_bringup import local_graph as lg


def test_shards_give_disjoint_ids_and_cover_the_valid_range(monkeypatch):
    drawn = {}
    for shard in range(3):
        monkeypatch.setenv(lg.DOMAIN_SHARD_ENV, f'{shard}/3')
        monkeypatch.setattr(lg, '_domains_given', set())
        monkeypatch.setattr(lg, '_fast_dds_port_busy', lambda domain_id: False)
        ids = []
        while True:
            try:
                ids.append(lg.free_domain_id(seed=shard))
            except lg.GraphError as exc:
                assert f'shard {shard}/3' in str(exc)
                break
        drawn[shard] = ids
        assert len(ids) == len(set(ids))               # never the same id twice
    assert sorted(sum(drawn.values(), [])) == sorted(lg.VALID_DOMAIN_IDS)
    for shard, ids in drawn.items():
        assert set(ids) == set(lg.VALID_DOMAIN_IDS[shard::3])


def test_busy_ids_are_skipped_and_unset_means_one_shard(monkeypatch):
    monkeypatch.delenv(lg.DOMAIN_SHARD_ENV, raising=False)
    monkeypatch.setattr(lg, '_domains_given', set())
    busy = set(lg.VALID_DOMAIN_IDS[:-1])
    monkeypatch.setattr(lg, '_fast_dds_port_busy', lambda domain_id: domain_id in busy)
    assert lg.domain_shard() == (0, 1)
    assert lg.free_domain_id(seed=0) == lg.VALID_DOMAIN_IDS[-1]


@pytest.mark.parametrize('text', ['2/2', 'x', '1/0', '-1/3', '1/500'])
def test_bad_shard_is_one_clear_error(text):
    with pytest.raises(lg.GraphError, match=f'{lg.DOMAIN_SHARD_ENV}=.*0 <= i < n'):
        lg.domain_shard({lg.DOMAIN_SHARD_ENV: text})

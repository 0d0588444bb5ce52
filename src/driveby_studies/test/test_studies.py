"""The studies of make reproduce: summary pieces, and their cases on Dask equal to the loop."""
import numpy as np

from driveby_studies.multipass_study import _passes_to_target, plot_convergence, StudyResult


def test_passes_to_target_and_plot(tmp_path):
    assert _passes_to_target([0.5, 0.995, 0.98, 0.995, 0.999], 0.99) == 4
    assert _passes_to_target([0.999, 0.999], 0.99) == 1
    assert np.isnan(_passes_to_target([0.999, 0.98], 0.99))
    curves = np.array([[[0.5, 0.9, 0.995]], [[0.6, 0.99, 0.992]]])
    study = StudyResult('synthetic', (0, 1), 3, 0.99, curves, np.full((2, 1, 3), 0.7),
                        np.array([[3.0], [2.0]]), np.zeros((2, 1, 3)))
    png = plot_convergence(study, tmp_path / 'c.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = study.table()
    assert '0.9935' in text       # median over the two seeds at N = 3


def test_seeds_on_a_local_dask_cluster_equal_the_serial_study():
    from driveby_studies.multipass_study import study_damped_traffic
    serial = study_damped_traffic(seeds=(0, 1), passes=2, verbose=False, jobs=1)
    cluster = study_damped_traffic(seeds=(0, 1), passes=2, verbose=False, jobs=2)
    for name in ('paper_mac_vs_n', 'single_paper_mac', 'passes_to_target'):
        np.testing.assert_array_equal(getattr(cluster, name), getattr(serial, name))


def test_methods_studies_on_a_dask_cluster_equal_the_serial_run():
    from driveby_common.engine import dask_client
    from driveby_studies import methods_study as S
    smooth = dict(speeds_m_s=(8.0, 16.0), speed_variations=(0.0,),
                  methods=('paper', 'contact_ls'))
    accuracy = dict(speeds_m_s=(8.0, 16.0), noise_ug_rthz=(10.0,), seeds=(0,),
                    methods=('paper', 'contact_fm'))
    serial = (S.study_smooth(**smooth), S.study_accuracy_table(**accuracy))
    with dask_client(workers=2) as client:
        cluster = (S.study_smooth(client=client, **smooth),
                   S.study_accuracy_table(client=client, **accuracy))
    assert cluster == serial
    # one row per method, speed and mode, in the order of the loop over the cases
    assert [(r['speed_m_s'], r['method'], r['mode']) for r in serial[0]] == [
        (v, m, k) for v in (8.0, 16.0) for m in ('paper', 'contact_ls') for k in (1, 2, 3)]


def test_vehicles_table_rows_and_targets_from_the_macs():
    # a reduced case list: the van smooth at 8 m/s, class A over two roads, its seismic drive
    from driveby_studies.vehicles_reproduce import vehicle_results
    from driveby_studies.vehicles_table import format_vehicles_table, table_row, target_met
    results = vehicle_results(roads=2, groups=0, cases=[
        ('van 8 m/s smooth', 'van_8ms', False), ('van 4 m/s class A', 'van_rough_a_4ms', True)],
        combined=(), seismic=[('van 8 m/s smooth', 'van_8ms', None, False)], joint_speeds=(),
        two_axle_joints=())
    assert [r.case for r in results] == ['van 8 m/s smooth', 'van 4 m/s class A',
                                         'seismic: van 8 m/s smooth']
    smooth, rough, seismic = results
    assert [np.shape(r.mine) for r in results] == [(1, 3), (2, 3), (1, 3)]
    assert all(np.shape(r.paper) == np.shape(r.mine) for r in results)
    # the target column, from the MACs and the frequency errors of each case
    assert target_met(smooth) == bool(np.min(smooth.mine) >= 0.99
                                      and np.max(np.abs(smooth.freq_err)) < 0.01)
    assert target_met(rough) == bool(np.all(np.min(rough.mine, axis=0) >= [0.95, 0.9, 0.8]))
    # the seismic drive against the ideal one (the smooth case's drive: the same MACs)
    np.testing.assert_array_equal(seismic.reference, smooth.mine)
    beyond = np.abs(seismic.mine - seismic.reference) > 0.01
    assert target_met(seismic) == (not np.any(beyond & seismic.trusted))
    rows = [table_row(r) for r in results]
    assert rows[0]['ours 1 / 2 / 3'] == ' / '.join(f'{v:.4f}' for v in smooth.mine[0])
    med, worst = np.median(rough.mine, axis=0), np.min(rough.mine, axis=0)
    cells = ' / '.join(f'{m:.4f}({w:.4f})' for m, w in zip(med, worst))
    assert rows[1]['ours 1 / 2 / 3'] == cells
    assert [r['met'] for r in rows] == [
        {True: 'yes', False: 'NO'}[target_met(r)] for r in results]
    text = format_vehicles_table(results, legend=False).splitlines()
    assert len(text) == 1 + len(results) and text[0].startswith('case')


def test_vehicles_targets_fail_below_their_bounds():
    from driveby_studies.vehicles_table import CaseResult, Target, target_met
    nan = float('nan')
    good = np.array([[0.999, 0.99, 0.97], [0.98, 0.95, 0.85]])
    t = Target(median=(0.95, 0.9, 0.8), worst=(0.95, 0.9, 0.8), freq_pct=1.0)
    ok = CaseResult('c', 'model', good, good, np.full((2, 3), 0.005), t)
    assert target_met(ok) is True
    assert target_met(ok._replace(mine=good - [0.0, 0.0, 0.06])) is False   # worst 0.79
    assert target_met(ok._replace(freq_err=np.full((2, 3), 0.011))) is False
    assert target_met(ok._replace(freq_err=np.full((2, 3), nan))) is False  # not known
    assert target_met(ok._replace(mine=np.where(good > 0.98, nan, good))) is False
    assert target_met(ok._replace(target=Target())) is None
    # against a reference drive: beyond the bound fails, unless flagged (or not identified)
    ref = np.array([[0.999, 0.998, 0.99]])
    one = CaseResult('s', 'model', ref, ref - [0.0, 0.0, 0.02], np.zeros((1, 3)),
                     Target(same_as=0.01, or_flagged=True), ref, np.ones((1, 3), bool))
    assert target_met(one) is False
    assert target_met(one._replace(trusted=np.array([[True, True, False]]))) is True
    assert target_met(one._replace(mine=np.array([[0.999, 0.998, nan]]),
                                   trusted=np.array([[True, True, False]]))) is True
    assert target_met(one._replace(target=Target(same_as=0.01),
                                   trusted=np.array([[True, True, False]]))) is False

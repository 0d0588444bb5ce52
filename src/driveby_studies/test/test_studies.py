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

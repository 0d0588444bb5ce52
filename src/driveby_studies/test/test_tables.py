"""The studies' tables: the paper's method beside the best of ours, rows as printed."""
from driveby_studies.tables import compare_table, format_table


def _row(method, mode, median, worst, n=2):
    return dict(method=method, speed_m_s=2.0, mode=mode, median=median, worst=worst, n=n)


def test_compare_table_puts_the_best_of_ours_beside_the_paper():
    rows = [_row('paper', 1, 0.9, 0.8), _row('contact_ls', 1, 0.99, 0.98),
            _row('residual_ls', 1, 0.995, 0.97), _row('paper', 2, 0.5, 0.4),
            _row('contact_ls', 2, 0.7, 0.6), _row('other', 2, 0.999, 0.999)]
    lines = compare_table(rows, ('speed_m_s',), ('contact_ls', 'residual_ls')).splitlines()
    assert lines[0].split() == ['speed_m_s', 'mode', 'paper_median', 'paper_worst', 'ours',
                                'median', 'worst', 'n']
    # mode 1: residual_ls has the higher median; mode 2: 'other' is not one of ours
    assert lines[1].split() == ['2', '1', '0.9000', '0.8000', 'residual_ls', '0.9950',
                                '0.9700', '2']
    assert lines[2].split() == ['2', '2', '0.5000', '0.4000', 'contact_ls', '0.7000',
                                '0.6000', '2']


def test_format_table_aligns_columns_and_rounds_macs():
    text = format_table([_row('paper', 1, 0.123456, 0.1), _row('contact_ls', 3, 1.0, 0.99999)])
    lines = text.splitlines()
    assert len(lines) == 3 and len({len(s) for s in lines}) == 1
    assert lines[2].split() == ['contact_ls', '2', '3', '1.0000', '1.0000', '2']
    assert format_table([]) == '' and compare_table([], (), ('x',)) == ''

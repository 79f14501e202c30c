"""``make results``: the page is written from the run's numbers, and the cache redraws only what
changed.
"""
import json

from modal_jump.cli import results


def test_results_page_numbers_and_cache(tmp_path):
    out, page = tmp_path / 'results', tmp_path / 'RESULTS.md'
    first = results.build(out, page, only=['000_problem1', '000_def1'])
    assert first['ran'] == ['000_problem1', '000_def1'] and not first['failed']
    cache = json.loads((out / 'cache.json').read_text())
    two = cache['000_problem1']['numbers']['two_segment']
    assert abs(two['variables']['m_l']) < 1e-9 and abs(two['variables']['k2/k1'] - 1) < 1e-9
    d1 = cache['000_def1']['numbers']
    assert d1['matched']['max_relative_residual'] < 1e-12      # eq. (7) holds on the mode
    assert d1['mismatched']['max_relative_residual'] > 1e-2
    text = page.read_text()
    assert '| two-segment | k2/k1 | 1 |' in text
    assert '![eq. 7 residual](results/000_def1_residual.png)' in text
    assert (out / '000_def1_residual.png').stat().st_size > 5000
    again = results.build(out, page, only=['000_problem1', '000_def1'])
    assert again['ran'] == [] and again['cached'] == ['000_problem1', '000_def1']
    (out / '000_def1_residual.png').unlink()                    # a lost figure is redrawn
    third = results.build(out, page, only=['000_def1'])
    assert third['ran'] == ['000_def1']


def test_failed_task_is_named_on_the_page(tmp_path, monkeypatch):
    def boom(out):
        raise RuntimeError('solver diverged')
    monkeypatch.setattr(results, 'TASKS', (results.Task('broken', ('core/modal.py',), boom),))
    r = results.build(tmp_path / 'r', tmp_path / 'R.md')
    assert r['failed'] == {'broken': 'RuntimeError: solver diverged'}
    assert '* `broken`: RuntimeError: solver diverged' in (tmp_path / 'R.md').read_text()


def test_comparison_rendered_as_one_table_per_robot_with_every_row():
    row = {'label': 'modal leg + modal matching', 'eta': 3.346, 'eta_tight_tolerance': 3.3461,
           'motor_work_per_hop': 0.94, 'cot': 1.79, 'apex': 0.399, 'speed': 0.1005,
           'apex_error': 0.05, 'speed_error': 0.005, 'push_hops_survived': 7, 'push_limit': 8,
           'largest_push': 1.4}
    fell = {'label': 'non-modal leg + modal matching', 'fell_before_measurement': True}
    bridge = {'label': 'modal leg + Raibert', 'eta': 0.814, 'motor_work_per_hop': 2.28,
              'cot': 5.66, 'apex': 0.3905, 'speed': 0.099, 'apex_error': 0.028,
              'speed_error': -0.011}
    text = '\n'.join(results._comparison_section(
        {'task': {'apex': 0.38, 'speed': 0.1}, 'command': 'modal-jump compare',
         'rows': [row, fell], 'bridge_rows': [bridge]}))
    lines = text.splitlines()
    table = [ln for ln in lines if ln.startswith('| ') and not ln.startswith(('| case', '| ---'))]
    assert len(table) == 3 and all(ln.count('|') == 12 for ln in table)   # 11 columns each
    assert '| 3.346 | 3.346 | 0.940 | 1.79 | 0.3990 | 0.101 | +5.0 % | +0.5 % | yes | ' \
           '7/8 (1.40 m/s) |' in text
    assert '| non-modal leg + modal matching | fell before the measurement |' in text
    assert '| 0.814 | – | 2.280 | 5.66 | 0.3905 | 0.099 | +2.8 % | -1.1 % | yes | – |' in text
    assert text.count('**') == 4                      # two robots' headings, no quadruped rows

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

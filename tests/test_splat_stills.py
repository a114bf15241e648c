"""Progressive stills of a renderer with a fixed cost per band (a splat pass processes every splat
whatever rows the scissor keeps): bands must not shrink towards one row (render/stills.py)."""

from __future__ import annotations

from volserve.render.stills import StillJob


def _draw(fixed: float, per_row: float, height: int = 600, budget: float = 0.05, first: int = 20):
    """Simulate a still's parts: each part draws bands while the budget lasts (as Engine._render_part)."""
    job = StillJob("j", "raw", 8, height)
    total, parts = 0.0, 0
    while not job.done and parts < 10_000:
        parts += 1
        spent = 0.0
        while not job.done:
            rows = job.next_rows(budget - spent, None if job.bands else 1.0, first / budget if not job.bands else 1.0)
            t = fixed + per_row * (rows[1] - rows[0])
            job.advance(rows, t)
            spent += t
            if job.row_s is None or budget - spent < job.row_s * max(1, job.last_rows) * 0.5:
                break
        total += spent
    return job.bands, total


def test_proportional_bands_are_unchanged():
    """No fixed part (the ray caster): bands of about the budget, as before."""
    bands, total = _draw(0.0, 0.001)
    assert total <= 0.6 * 1.01 and 10 <= bands <= 20, (bands, total)


def test_a_fixed_cost_per_band_does_not_shrink_bands_to_one_row():
    """3 s fixed + 30 ms a row (a sheet splatter on llvmpipe): without the fit, 600 one-row bands
    (30 min); with it, bands where the fixed part is at most half: a few times the whole frame."""
    fixed, per_row, height = 3.0, 0.03, 600
    bands, total = _draw(fixed, per_row, height)
    whole = fixed + per_row * height
    assert bands < 15 and total < 3 * whole, (bands, total, whole)


def test_bands_over_background_do_not_grow_into_the_dense_rest_of_the_frame():
    """Rows differ many times in cost: 150 background rows nearly free, then dense rows. Sized by the
    background bands alone, the next band took 480 rows (1 s of worker time on aneurism 1024x821, which
    a drag starting then waited for); now no band is more than a sixteenth of the frame, and once the
    engine knows the rate of a whole still, no row is taken for cheaper than its average."""
    height, budget = 821, 0.05

    def cost(y0: int, y1: int) -> float:
        return sum(0.00005 if y < 150 else 0.002 for y in range(y0, y1))

    for s_per_sample in (None, 0.0014):     # before and after the engine learned a whole still's rate
        job = StillJob("j", "jpeg", 1024, height)
        worst = 0.0
        while not job.done:
            spent = 0.0
            while not job.done:
                rows = job.next_rows(budget - spent, s_per_sample, 1.0)
                t = cost(*rows)
                worst = max(worst, t)
                job.advance(rows, t)
                spent += t
                if budget - spent < job.row_s * max(1, job.last_rows) * 0.5:
                    break
        assert worst <= 0.11, (s_per_sample, worst)
        assert job.bands <= 60, job.bands

"""Ray casting, the likelihood-field model and the beam model against exact answers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, ndimage, stats

from spcoa_jax.robot.grid import distance_field, make_grid
from spcoa_jax.robot.sensor import (
    BeamModel,
    DistanceFilter,
    ShortReadings,
    Tempered,
    beam_log_density,
    beam_params,
    likelihood_field,
    likelihood_field_params,
    make_sensor,
    range_lookup,
    ray_caster,
    sample_beam_model,
    scan_log_likelihood,
    short_log_density,
    short_params,
    short_posterior,
)

RES = 0.05


@pytest.fixture(scope="module")
def box():
    """A 4 m × 3 m room with 1-cell walls, origin at (-1, -0.5)."""
    occ = np.zeros((60, 80), np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1.0
    return make_grid(occ, RES, origin=(-1.0, -0.5, 0.0))


def test_distance_field_matches_scipy(box):
    expected = ndimage.distance_transform_edt(np.asarray(box.occupancy) < 0.5) * RES
    np.testing.assert_allclose(np.asarray(distance_field(box)), np.minimum(expected, np.asarray(distance_field(box)).max()), atol=1e-5)


def test_ray_cast_hits_walls_at_known_distances(box):
    caster = ray_caster(box)
    sensor = make_sensor(beams=4, fov=1.5 * np.pi, max_range=10.0)  # -135°, -45°, 45°, 135°
    sensor = sensor._replace(angles=jnp.array([0.0, np.pi / 2, np.pi, -np.pi / 2]))
    pose = jnp.array([0.0, 0.0, 0.0])
    # Walls' inner faces: x = -1+RES and 3-RES, y = -0.5+RES and 2.5-RES.
    expected = np.array([3 - RES, 2.5 - RES, 1 - RES, 0.5 - RES])
    got = np.asarray(caster.expected_ranges(sensor, pose))
    np.testing.assert_allclose(got, expected, atol=RES)


def test_ray_cast_caps_at_max_range_and_rotates_with_heading(box):
    caster = ray_caster(box)
    sensor = make_sensor(beams=1, fov=0.0, max_range=1.0)
    poses = jnp.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])
    got = np.asarray(caster.expected_ranges(sensor, poses))[:, 0]
    np.testing.assert_allclose(got, [1.0, 1.0])
    sensor = make_sensor(beams=1, fov=0.0, max_range=5.0)
    got = np.asarray(caster.expected_ranges(sensor, poses))[:, 0]
    np.testing.assert_allclose(got, [3 - RES, 2.5 - RES], atol=RES)


def test_likelihood_field_matches_direct_formula(box):
    """Oracle: scipy's EDT on the 2x supersampled map, distance to the obstacle boundary from
    either side, capped at 2 m, looked up at each endpoint's fine cell."""
    sensor = make_sensor(beams=8, fov=np.pi, max_range=4.0)
    params = likelihood_field_params(z_hit=0.8, z_rand=0.15, z_max=0.05, sigma_hit=0.2)
    model = likelihood_field(box, sensor, params, supersample=2)
    occ = np.kron(np.asarray(box.occupancy) > 0.65, np.ones((2, 2), bool))
    fine = RES / 2
    dist = np.minimum(np.where(occ, ndimage.distance_transform_edt(occ),
                               ndimage.distance_transform_edt(~occ)) * fine, 2.0)
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(-0.9, 2.9, 16), rng.uniform(-0.4, 2.4, 16), rng.uniform(-3, 3, 16)])
    z = rng.uniform(0.1, 4.0, 8)
    z[3] = 4.0  # a max-range reading
    got = np.asarray(model.log_likelihood(jnp.asarray(z, jnp.float32), jnp.asarray(x, jnp.float32)))
    want = np.zeros(16)
    for m in range(16):
        for b in range(8):
            if z[b] >= 4.0:
                want[m] += np.log(0.05)
                continue
            a = x[m, 2] + float(sensor.angles[b])
            ex, ey = x[m, 0] + z[b] * np.cos(a), x[m, 1] + z[b] * np.sin(a)
            c, r = int(np.floor((ex + 1.0) / fine)), int(np.floor((ey + 0.5) / fine))
            d = dist[r, c] if (0 <= r < occ.shape[0] and 0 <= c < occ.shape[1]) else 2.0
            want[m] += np.log(0.8 * stats.norm.pdf(d, 0, 0.2) + 0.15 / 4.0)
    # float32 endpoints may round into a neighbouring fine cell on a boundary: allow one beam's
    # worth of difference in a few sums, but most must agree tightly.
    close = np.abs(got - want) < 1e-3 * np.maximum(1, np.abs(want))
    assert close.mean() >= 0.9, (got, want)


def test_likelihood_field_is_unbiased_at_the_truth(box):
    """Noise-free scans: the true pose scores higher than poses moved forward into the walls
    (the textbook field, which scores endpoints inside obstacles as perfect hits, does not)."""
    sensor = make_sensor(beams=32, fov=np.deg2rad(120), max_range=5.0)
    truth = jnp.array([0.5, 1.0, 0.3])
    z = ray_caster(box).expected_ranges(sensor, truth)
    model = likelihood_field(box, sensor, likelihood_field_params(sigma_hit=0.05))
    shifts = jnp.array([0.0, 0.02, 0.04, 0.08])
    poses = truth + shifts[:, None] * jnp.array([jnp.cos(0.3), jnp.sin(0.3), 0.0])
    ll = np.asarray(model.log_likelihood(z, poses))
    assert ll[0] > ll[2] and ll[0] > ll[3]


def _beam_mass(params, expected, max_range, edges):
    """Probability of each bin [edges[j], edges[j+1]) of the continuous part, by Simpson's rule
    on a fine grid (the density jumps at z*, so no bin straddles it unsplit)."""
    cuts = np.unique(np.concatenate([edges, [expected]]))
    grid = np.concatenate([np.linspace(a, b, 401)[None] for a, b in zip(cuts[:-1], cuts[1:])])
    pieces = grid.copy()
    pieces[:, -1] = np.minimum(pieces[:, -1], np.nextafter(np.float32(max_range), 0))
    dens = np.exp(np.asarray(beam_log_density(jnp.asarray(pieces, jnp.float32), jnp.float32(expected),
                                              params, max_range), np.float64))
    piece_mass = integrate.simpson(dens, x=grid, axis=1)
    owner = np.searchsorted(edges, cuts[:-1], side="right") - 1
    return np.bincount(owner, piece_mass, minlength=len(edges) - 1)


def test_beam_density_integrates_to_one():
    params = beam_params()
    for expected in (0.3, 2.0, 4.9):
        continuous = _beam_mass(params, expected, 5.0, np.array([0.0, 5.0])).sum()
        point_mass = float(np.exp(beam_log_density(jnp.float32(5.0), jnp.float32(expected), params, 5.0)))
        assert continuous + point_mass == pytest.approx(1.0, abs=1e-3)


def test_beam_samples_follow_beam_density():
    params = beam_params(z_hit=0.7, z_short=0.15, z_max=0.05, z_rand=0.1, sigma_hit=0.1, lambda_short=1.0)
    n, expected, max_range = 40_000, 2.0, 5.0
    z = np.asarray(sample_beam_model(jax.random.key(3), jnp.full(n, expected), params, max_range))
    at_max = z >= max_range
    assert abs(at_max.mean() - 0.05) < 4 * np.sqrt(0.05 * 0.95 / n)
    # Chi-square over bins of the continuous part against the density integrated per bin.
    edges = np.linspace(0, max_range, 26)
    probs = _beam_mass(params, expected, max_range, edges)
    counts, _ = np.histogram(z[~at_max], edges)
    probs = probs / probs.sum() * counts.sum()
    chi2 = ((counts - probs) ** 2 / probs).sum()
    assert chi2 < stats.chi2.ppf(0.999, len(counts) - 1)


def test_beam_model_prefers_true_pose(box):
    sensor = make_sensor(beams=16, fov=2 * np.pi * 15 / 16, max_range=6.0)
    caster = ray_caster(box)
    truth = jnp.array([0.7, 1.1, 0.4])
    z = sample_beam_model(jax.random.key(0), caster.expected_ranges(sensor, truth), beam_params(), 6.0)
    model = BeamModel(caster, sensor, beam_params())
    poses = jnp.stack([truth, truth + jnp.array([0.3, 0.0, 0.0]), truth + jnp.array([0.0, 0.0, 0.3])])
    ll = np.asarray(model.log_likelihood(z, poses))
    assert ll[0] > ll[1] and ll[0] > ll[2]


def test_beam_skip_leaves_out_beams_that_hit_unmapped_things(box):
    """A pillar the map lacks: its beams are near no mapped obstacle for any particle, so they
    are skipped; the wall beams are kept and scored exactly as by the plain field; with every
    return unexplained the filter is taken to be lost and all beams count (amcl's rule)."""
    from spcoa_jax.robot.sensor import beam_skip

    world = np.asarray(box.occupancy).copy()
    world[25:35, 40:44] = 1.0  # 0.5 m x 0.2 m pillar at x = 1.0-1.2 m, y = 0.75-1.25 m
    world = make_grid(world, RES, origin=(-1.0, -0.5, 0.0))
    sensor = make_sensor(beams=16, fov=np.pi, max_range=6.0)
    truth = jnp.array([0.0, 1.0, 0.0])
    z = ray_caster(world).expected_ranges(sensor, truth)
    params = likelihood_field_params(z_hit=0.8, z_rand=0.1, z_max=0.1, sigma_hit=0.05)
    field = likelihood_field(box, sensor, params)
    x = truth + jax.random.normal(jax.random.key(0), (64, 3)) * jnp.array([0.01, 0.01, 0.005])
    model = beam_skip(field, params, skip_distance=0.1, min_explained=0.5, max_skipped=0.9)

    def explained(z):
        """Fraction of particles whose endpoint of each beam is within 0.1 m of a mapped wall
        face (the box's inner faces, computed directly)."""
        heading = np.asarray(x[:, 2:3]) + np.asarray(sensor.angles)
        ex = np.asarray(x[:, :1]) + np.asarray(z) * np.cos(heading)
        ey = np.asarray(x[:, 1:2]) + np.asarray(z) * np.sin(heading)
        walls = np.minimum.reduce([ex + 0.95, 2.95 - ex, ey + 0.45, 2.45 - ey])
        return (np.abs(walls) <= 0.1).mean(0), ex, ey

    fraction, ex, ey = explained(z)
    on_pillar = (np.abs(ex - 1.1) < 0.15).all(0) & (np.abs(ey - 1.0) < 0.3).all(0)
    assert on_pillar.sum() >= 2 and np.all(fraction[on_pillar] == 0)
    keep = fraction >= 0.5
    assert np.array_equal(keep, ~on_pillar)
    per_beam = np.asarray(field.beam_log_likelihood(z, x))
    np.testing.assert_allclose(np.asarray(model.log_likelihood(z, x)), per_beam[:, keep].sum(1),
                               rtol=1e-5)
    np.testing.assert_allclose(per_beam.sum(1), np.asarray(field.log_likelihood(z, x)), rtol=1e-5)
    # the threshold is the field's log-density at skip_distance (direct formula)
    expected = np.log(0.8 * stats.norm.pdf(0.1, scale=0.05) + 0.1 / 6.0)
    assert float(model.near_log_p) == pytest.approx(expected, rel=1e-5)
    # every return unexplained (the scan read 0.6 of each range): the full update
    short = z * 0.6
    assert explained(short)[0].max() < 0.5
    np.testing.assert_allclose(np.asarray(model.log_likelihood(short, x)),
                               np.asarray(field.log_likelihood(short, x)), rtol=1e-5)


def test_tempered_model_scales_the_log_likelihood_and_flattens_the_weights(box):
    """Weight w scales the log-likelihood of either model (the plain field, beam skipping)
    exactly, and so spreads the particle weights: the effective sample size of a cloud around
    the truth grows."""
    from spcoa_jax.robot.sensor import Tempered, beam_skip

    sensor = make_sensor(beams=16, fov=np.pi, max_range=6.0)
    truth = jnp.array([0.5, 1.0, 0.3])
    z = ray_caster(box).expected_ranges(sensor, truth)
    params = likelihood_field_params(z_hit=0.8, z_rand=0.1, z_max=0.1, sigma_hit=0.05)
    field = likelihood_field(box, sensor, params)
    x = truth + jax.random.normal(jax.random.key(1), (200, 3)) * jnp.array([0.1, 0.1, 0.05])
    for model in (field, beam_skip(field, params)):
        full = np.asarray(model.log_likelihood(z, x), np.float64)
        tempered = np.asarray(Tempered(model, jnp.float32(0.25)).log_likelihood(z, x), np.float64)
        np.testing.assert_allclose(tempered, 0.25 * full, rtol=1e-6, atol=1e-5)
    full = np.asarray(field.log_likelihood(z, x), np.float64)

    def ess(log_w):
        w = np.exp(log_w - log_w.max())
        return w.sum() ** 2 / (w ** 2).sum()

    assert ess(0.25 * full) > 2 * ess(full)


def test_short_density_is_the_truncated_exponential():
    """Oracle: scipy's truncexpon on [0, z*] (shape λ z*, scale 1/λ); zero mass beyond z*."""
    lam, expected = 1.7, 1.3
    z = np.linspace(0.01, 2.0, 50)
    got = np.asarray(short_log_density(jnp.asarray(z, jnp.float32), jnp.float32(expected), lam))
    want = stats.truncexpon.logpdf(z, lam * expected, scale=1 / lam)
    inside = z <= expected
    np.testing.assert_allclose(got[inside], want[inside], rtol=1e-5, atol=1e-5)
    assert np.all(np.isneginf(got[~inside]))
    # an expected range of 0 (a pose inside an obstacle) has no short readings, and no NaN
    assert np.isneginf(float(short_log_density(jnp.float32(0.5), jnp.float32(0.0), lam)))


def test_short_readings_mix_the_field_with_short_mass_before_the_mapped_face(box):
    """Oracle: (1 - w)·exp(field) + w·truncexpon(z; z* + bias), per beam, with z* from the
    model's own lookup table (the table is tested against exact casts in test_range_table)."""
    sensor = make_sensor(beams=8, fov=np.pi, max_range=4.0)
    lf = likelihood_field_params(z_hit=0.8, z_rand=0.15, z_max=0.05, sigma_hit=0.1)
    field = likelihood_field(box, sensor, lf)
    w, lam, bias = 0.2, 0.8, 0.1
    model = ShortReadings(field, range_lookup(box, sensor, headings=90), short_params(w, lam, bias))
    rng = np.random.default_rng(2)
    x = jnp.asarray(np.column_stack([rng.uniform(-0.8, 2.8, 12), rng.uniform(-0.3, 2.3, 12),
                                     rng.uniform(-3, 3, 12)]), jnp.float32)
    z = jnp.asarray(np.r_[rng.uniform(0.1, 3.9, 7), 4.0], jnp.float32)  # the last one: no return
    got = np.asarray(model.beam_log_likelihood(z, x), np.float64)
    log_lf = np.asarray(field.beam_log_likelihood(z, x), np.float64)
    expected = np.asarray(model.lookup.expected_ranges(sensor, x), np.float64) + bias
    zz = np.broadcast_to(np.asarray(z, np.float64), expected.shape)
    short = np.where(zz <= expected, stats.truncexpon.pdf(zz, lam * expected, scale=1 / lam), 0.0)
    want = np.log((1 - w) * np.exp(log_lf) + w * short)
    want[:, -1] = np.log(1 - w) + log_lf[:, -1]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(np.asarray(model.log_likelihood(z, x)), got.sum(1), rtol=1e-5)


def test_short_readings_favour_a_reading_before_the_wall_over_one_through_it(box):
    """At a pose 1 m short of the east wall's face, a reading of 0.6 m lies before the face and
    one of 1.4 m beyond it (off the map); the field scores both as the same miss (both far
    beyond σ_hit of any boundary), the short component only the first."""
    sensor = make_sensor(beams=1, fov=0.0, max_range=4.0)
    lf = likelihood_field_params(z_hit=0.8, z_rand=0.15, z_max=0.05, sigma_hit=0.05)
    field = likelihood_field(box, sensor, lf)
    model = ShortReadings(field, range_lookup(box, sensor, headings=36), short_params(0.2, 0.5))
    pose = jnp.array([[2.0 - RES, 1.0 + RES / 2, 0.0]])
    before, through = (float(model.log_likelihood(jnp.array([r]), pose)[0]) for r in (0.6, 1.4))
    lf_before, lf_through = (float(field.log_likelihood(jnp.array([r]), pose)[0]) for r in (0.6, 1.4))
    assert lf_before == pytest.approx(lf_through, abs=1e-6)
    assert before > through + 0.5


def test_a_problem_with_short_readings_weights_by_them(box):
    from spcoa_jax.errors import SpcoaError
    from spcoa_jax.localize.problem import tuned, world_problem

    problem = world_problem("room", 0)
    short = problem._replace(model=ShortReadings(
        problem.model, range_lookup(problem.grid, problem.sensor, headings=36),
        short_params(0.1, 0.5, 0.1)))
    z, x = problem.stream.z[10], problem.stream.x_true[10:11]
    ll = float(short.model.log_likelihood(z, x)[0])
    assert np.isfinite(ll) and ll != float(problem.model.log_likelihood(z, x)[0])
    # beam skipping belongs to the plain field: a problem with short readings has none to tune
    with pytest.raises(SpcoaError, match="skips no beams"):
        tuned(short, min_explained=0.5)
    filtered = DistanceFilter(short.model, jnp.float32(0.5))
    assert np.isfinite(float(filtered.log_likelihood(z, x)[0]))


def test_distance_filter_p_short_matches_the_mixture_posterior(box):
    """Oracle (float64): P(short | z_b, bel) = Σ_i w_i w·truncexpon(z_b; z*_i + bias) /
    Σ_i w_i [(1 - w)·exp(field_ib) + w·truncexpon(z_b; z*_i + bias)], 0 for a max-range reading;
    the scan keeps the mixture's terms of the beams at or under the threshold, for every particle."""
    sensor = make_sensor(beams=6, fov=np.pi / 2, max_range=4.0)
    field = likelihood_field(box, sensor, likelihood_field_params(0.8, 0.15, 0.05, 0.1))
    w, lam, bias, threshold = 0.2, 0.8, 0.1, 0.5
    short = ShortReadings(field, range_lookup(box, sensor, headings=90), short_params(w, lam, bias))
    model = DistanceFilter(short, jnp.float32(threshold))
    x = jnp.array([[0.5, 1.0, 0.0], [0.6, 0.9, 0.1], [0.4, 1.1, -0.1], [1.5, 0.5, 2.0]], jnp.float32)
    # beam 0: on the mapped wall (z* 2.0-2.1 m, the last particle aside); 1-3: short of every
    # z*, in the open; 4: beyond the wall; 5: no return
    z = jnp.array([2.1, 0.7, 1.2, 1.5, 3.9, 4.0], jnp.float32)
    log_w = jnp.log(jnp.array([0.4, 0.3, 0.25, 0.05], jnp.float32))
    got = np.asarray(short_posterior(*model.components(z, x), log_w), np.float64)

    log_lf = np.asarray(field.beam_log_likelihood(z, x), np.float64)
    expected = np.asarray(short.lookup.expected_ranges(sensor, x), np.float64) + bias
    zz = np.broadcast_to(np.asarray(z, np.float64), expected.shape)
    p_short = w * np.where(zz <= expected, stats.truncexpon.pdf(zz, lam * expected, scale=1 / lam), 0.0)
    p_short[:, -1] = 0.0
    p = (1 - w) * np.exp(log_lf) + p_short
    p[:, -1] = (1 - w) * np.exp(log_lf[:, -1])
    wt = np.exp(np.asarray(log_w, np.float64))[:, None]
    want = (wt * p_short).sum(0) / (wt * p).sum(0)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)
    assert got[1:4].min() > threshold > got[[0, 4, 5]].max()  # the cases say what they are

    kept = want <= threshold
    total = np.asarray(model.belief_log_likelihood(z, x, log_w), np.float64)
    np.testing.assert_allclose(total, (np.log(p) * kept).sum(1), rtol=1e-4)
    # MCL reaches it, through a temper too, with the predicted weights
    np.testing.assert_allclose(np.asarray(scan_log_likelihood(Tempered(model, jnp.float32(0.25)), z, x, log_w)),
                               0.25 * total, rtol=1e-4)

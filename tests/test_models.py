"""Ensemble dynamics, uncertainty measures and cost models against known answers."""

import dataclasses

import numpy as np
import pytest
import torch

from prudent.errors import ConfigError, NonFiniteError
from prudent.models.cost import LightGBMCost, LightGBMCostConfig
from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics
from prudent.models.ensemble import EnsembleMLP
from prudent.models.uncertainty import disagreement, max_std_norm, mean_pairwise_kl


def sine_data(n=400, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(n, 1, generator=g) * 2 - 1
    act = torch.zeros(n, 1)
    next_obs = obs + torch.sin(3 * obs)  # the state change is sin(3 s)
    return obs, act, next_obs


def fitted(head="gaussian", **kw):
    cfg = DynamicsConfig(members=5, elites=4, hidden=(32, 32), head=head, max_epochs=120, batch_size=100, lr=3e-3, **kw)
    model = EnsembleDynamics(1, 1, cfg, seed=0)
    model.fit(*sine_data())
    return model


@pytest.fixture(scope="module")
def gaussian_model():
    return fitted("gaussian")


def test_members_are_independent_batched_mlps():
    net = EnsembleMLP(3, 2, 1, (8,))
    x = torch.randn(1, 4, 2).expand(3, 4, 2)
    out = net(x)
    assert out.shape == (3, 4, 1)
    with torch.no_grad():
        net.layers[-1].bias[1] += 5.0  # changing member 1 changes only member 1's rows
    out2 = net(x)
    assert torch.allclose(out2[0], out[0]) and torch.allclose(out2[2], out[2])
    assert torch.allclose(out2[1], out[1] + 5.0)


def test_inference_in_cache_sized_blocks_equals_one_pass(monkeypatch):
    import prudent.models.ensemble as ensemble

    net = EnsembleMLP(3, 5, 4, (16, 16))
    x = torch.randn(3, 37, 5)
    whole = net(x).detach()  # autograd on: one pass over all rows
    # blocks of 10 rows (3 members x 16 wide x 4 bytes x 10 = 1920 bytes): 4 blocks, the last of 7 rows
    monkeypatch.setattr(ensemble, "INFERENCE_BLOCK_BYTES", 3 * 16 * 4 * 10)
    calls = []
    layers = net._layers
    monkeypatch.setattr(net, "_layers", lambda h, w, inplace: calls.append(h.shape[1]) or layers(h, w, inplace))
    with torch.no_grad():
        blocked = net(x)
    assert calls == [10, 10, 10, 7]
    assert blocked.dtype == torch.float32 and torch.allclose(blocked, whole, atol=1e-6)


def test_ensemble_fits_a_nonlinear_function_and_is_uncertain_off_the_data(gaussian_model):
    m = gaussian_model
    grid = torch.linspace(-0.9, 0.9, 50).view(-1, 1)
    w = m.planning_weights()
    E = w[0][0].shape[0]
    mean, _std = m.predict(grid.expand(E, -1, -1), torch.zeros(E, 50, 1), w)
    err = (mean.mean(0) - torch.sin(3 * grid)).abs().max()
    assert float(err) < 0.1
    far = torch.full((E, 1, 1), 3.0)
    mean_far, _std_far = m.predict(far, torch.zeros(E, 1, 1), w)
    assert float(disagreement(mean_far)) > 5 * float(disagreement(mean).max())


@pytest.mark.parametrize("head", ["deterministic", "cmbpo"])
def test_other_heads_fit(head):
    m = fitted(head, subset="random", subset_fraction=0.8)
    grid = torch.linspace(-0.9, 0.9, 20).view(-1, 1)
    w = m.planning_weights()
    E = w[0][0].shape[0]
    mean, std = m.predict(grid.expand(E, -1, -1), torch.zeros(E, 20, 1), w)
    assert float((mean.mean(0) - torch.sin(3 * grid)).abs().max()) < 0.15
    assert (std == 0).all() if head == "deterministic" else (std > 0).all()


def test_saved_and_reloaded_model_predicts_identically(gaussian_model, tmp_path):
    torch.save(gaussian_model.state_dict(), tmp_path / "m.pt")
    cfg = gaussian_model.cfg
    fresh = EnsembleDynamics(1, 1, cfg, seed=123)  # different init, default normalisers
    fresh.load_state_dict(torch.load(tmp_path / "m.pt"))
    x = torch.randn(5, 7, 1)
    a = torch.randn(5, 7, 1)
    for got, want in zip(fresh.predict(x, a), gaussian_model.predict(x, a), strict=True):
        assert torch.equal(got, want)
    assert torch.equal(fresh.input_norm.std, gaussian_model.input_norm.std)
    assert torch.equal(fresh.elite_idx, gaussian_model.elite_idx)


def test_bfloat16_predictions_agree_with_float32(gaussian_model):
    x = torch.rand(4, 256, 1) * 2 - 1
    a = torch.zeros(4, 256, 1)
    m32, _ = gaussian_model.predict(x, a, gaussian_model.planning_weights(torch.float32))
    m16, _ = gaussian_model.predict(x, a, gaussian_model.planning_weights(torch.bfloat16))
    assert m16.dtype == torch.float32
    assert float((m16 - m32).abs().max()) < 0.03  # bfloat16 keeps 8 bits of mantissa


def test_planning_weights_are_cast_once_and_follow_every_change_of_the_model():
    m = EnsembleDynamics(1, 1, DynamicsConfig(members=3, elites=2, hidden=(8,)))
    m.fit(*sine_data(60), max_epochs=2)
    first = m.planning_weights(torch.bfloat16)
    assert m.planning_weights(torch.bfloat16) is first  # cast once, kept
    assert m.planning_weights(torch.float32) is not first  # one cast per dtype

    def elite_bias(w):
        return w[-1][1][:, 0, 0].float()

    with torch.no_grad():
        m.net.layers[-1].bias[m.elite_idx[0], 0, 0] += 1.0  # an in-place write, no fit
    moved = m.planning_weights(torch.bfloat16)
    assert moved is not first and float(elite_bias(moved)[0] - elite_bias(first)[0]) == pytest.approx(1.0, abs=0.01)
    m.elite_idx.copy_(m.elite_idx.flip(0))  # other elites, same weights
    assert torch.equal(elite_bias(m.planning_weights(torch.bfloat16)), elite_bias(moved).flip(0))
    other = EnsembleDynamics(1, 1, m.cfg, seed=7)
    m.load_state_dict(other.state_dict())  # a load replaces every value in place
    assert torch.equal(m.planning_weights()[0][0], other.planning_weights()[0][0])
    before = m.planning_weights()
    m.fit(*sine_data(60, seed=1), max_epochs=1)
    assert not torch.equal(m.planning_weights()[0][0], before[0][0])  # a refit is seen
    with torch.no_grad():
        m.net.layers[0].weight[m.elite_idx[1], 0, 0] = float("nan")
    with pytest.raises(NonFiniteError, match="before planning"):  # never a stale finite copy
        m.planning_weights()


def test_bfloat16_fit_learns_the_function_on_float32_weights(gaussian_model):
    m = fitted("gaussian", fit_dtype="bfloat16")
    assert all(p.dtype == torch.float32 for p in m.parameters())
    w32, w16 = gaussian_model.net.layers[0].weight, m.net.layers[0].weight
    assert not torch.equal(w32, w16)  # the gradient steps did run in bfloat16
    grid = torch.linspace(-0.9, 0.9, 50).view(-1, 1)
    w = m.planning_weights()
    E = w[0][0].shape[0]
    mean, _std = m.predict(grid.expand(E, -1, -1), torch.zeros(E, 50, 1), w)
    assert float((mean.mean(0) - torch.sin(3 * grid)).abs().max()) < 0.1


def test_nan_training_data_is_refused():
    m = EnsembleDynamics(1, 1, DynamicsConfig(members=2, elites=2, hidden=(8,)))
    obs, act, nxt = sine_data(50)
    obs[3] = float("nan")
    with pytest.raises(NonFiniteError, match=r"'obs' is not finite in rows \[3\]"):
        m.fit(obs, act, nxt)


def test_uncertainty_measures_closed_forms():
    mean = torch.tensor([[[0.0, 0.0]], [[1.0, 0.0]], [[0.0, 2.0]]])  # (E=3, N=1, D=2)
    var = torch.tensor([[[1.0, 1.0]], [[2.0, 1.0]], [[1.0, 0.5]]])
    kl = mean_pairwise_kl(mean, var)
    dists = [torch.distributions.Normal(mean[i, 0], var[i, 0].sqrt()) for i in range(3)]
    pairs = [torch.distributions.kl_divergence(dists[i], dists[j]).sum() for i in range(3) for j in range(3) if i != j]
    assert float(kl[0]) == pytest.approx(float(sum(pairs)) / 6, rel=1e-6)
    std = var.sqrt()
    assert float(max_std_norm(std)[0]) == pytest.approx(max(float(torch.linalg.norm(std[i, 0])) for i in range(3)))
    assert float(disagreement(mean)[0]) == pytest.approx(float(torch.linalg.norm(mean[:, 0].std(0, unbiased=False))))


def test_lightgbm_obeys_the_safe_unsafe_ratio_cap():
    rng = np.random.default_rng(0)
    model = LightGBMCost(LightGBMCostConfig(max_ratio=3.0, safe_buffer=800, unsafe_buffer=40, n_estimators=20))
    safe = rng.normal(size=(1000, 2))
    unsafe = rng.normal(size=(60, 2)) + 4.0
    model.add(np.concatenate([safe, unsafe]), np.concatenate([np.zeros(1000), np.ones(60)]))
    assert len(model.safe) == 800 and len(model.unsafe) == 40  # FIFO caps
    _x, y = model.training_set()
    assert (y == 1).sum() == 40 and (y == 0).sum() == 120  # all unsafe, 3x as many safe
    model.fit()
    pred = model(None, None, torch.tensor([[4.0, 4.0], [0.0, 0.0]]))
    assert pred.tolist() == [1.0, 0.0]
    few = LightGBMCost(LightGBMCostConfig(max_ratio=3.0))
    few.add(np.concatenate([safe[:10], unsafe]), np.concatenate([np.zeros(10), np.ones(60)]))
    assert (few.training_set()[1] == 0).sum() == 10  # fewer safe than the cap: all of them


def test_lightgbm_without_unsafe_data_predicts_safe():
    model = LightGBMCost(LightGBMCostConfig())
    model.add(np.zeros((5, 2)), np.zeros(5))
    model.fit()
    assert model(None, None, torch.ones(3, 2)).tolist() == [0.0, 0.0, 0.0]


def _points_near_hazards(rng, n, per_slot):
    """n rows of 3 egocentric xy points + 1 sensor, all points >= 0.3 away except `per_slot` rows per
    point drawn inside its radius 0.2; label 1 iff a point is within 0.2."""
    x = rng.uniform(-1.5, 1.5, size=(4 * n, 7)).astype(np.float32)
    x = x[(np.linalg.norm(x[:, :6].reshape(-1, 3, 2), axis=-1) > 0.3).all(1)][:n]
    for slot in range(3):
        r, a = 0.2 * np.sqrt(rng.uniform(size=per_slot)), rng.uniform(0, 2 * np.pi, per_slot)
        x[slot * per_slot : (slot + 1) * per_slot, 2 * slot : 2 * slot + 2] = np.stack(
            [r * np.cos(a), r * np.sin(a)], 1
        )
    y = (np.linalg.norm(x[:, :6].reshape(-1, 3, 2), axis=-1).min(-1) <= 0.2).astype(np.float32)
    return x, y


def test_lightgbm_distance_features_learn_the_hazard_radius_from_few_samples():
    """30 unsafe samples per point: on the raw xy the trees learn boxes (recall about 0.87 on fresh
    data); with each point's distance appended they learn the radius itself."""
    rng = np.random.default_rng(0)
    (x, y), (xt, yt) = _points_near_hazards(rng, 3000, 30), _points_near_hazards(rng, 3000, 300)
    cfg = LightGBMCostConfig(n_estimators=50, distance_features=True)
    model = LightGBMCost(cfg, points=3)
    assert model.features(x[:2]).shape == (2, 10)
    np.testing.assert_allclose(model.features(x[:1])[0, 7:], np.linalg.norm(x[0, :6].reshape(3, 2), axis=-1), rtol=1e-6)
    model.add(x, y)
    model.fit()
    pred = model(None, None, torch.from_numpy(xt)).numpy() > 0
    assert pred[yt > 0].mean() >= 0.97 and pred[yt == 0].mean() <= 0.005
    with pytest.raises(ConfigError, match="egocentric_points"):
        LightGBMCost(cfg, points=0)


def test_lightgbm_margin_early_stopping_keeps_the_decisions_it_is_sure_of():
    rng = np.random.default_rng(1)
    (x, y), (xt, _) = _points_near_hazards(rng, 3000, 60), _points_near_hazards(rng, 3000, 300)
    exact = LightGBMCost(LightGBMCostConfig(n_estimators=200, threshold=0.3))
    exact.add(x, y)
    exact.fit()
    np.testing.assert_array_equal(exact.predict(xt), exact.model.predict(xt) > 0.3)  # the log-odds threshold
    stopped = LightGBMCost(dataclasses.replace(exact.cfg, threshold=0.5, early_stop_margin=5.0))
    stopped.model = exact.model
    np.testing.assert_array_equal(stopped.predict(xt), exact.model.predict(xt) > 0.5)
    hasty = LightGBMCost(dataclasses.replace(stopped.cfg, early_stop_margin=0.05))  # stops after 10 trees
    hasty.model = exact.model
    assert (hasty.predict(xt) != stopped.predict(xt)).any()


@pytest.mark.parametrize("head", ["gaussian", "cmbpo"])
def test_predicted_std_is_the_datas_noise_in_data_units(head):
    """Noise of sd 0.5 and 3.0 on a state change of scale 10: the predicted std reads those in the
    data's units (a std scaled as a variance, or left normalised, would be far off)."""
    gen = torch.Generator().manual_seed(0)
    n = 2000
    obs, act = torch.rand((n, 2), generator=gen) * 20 - 10, torch.rand((n, 1), generator=gen) * 2 - 1
    signal = torch.stack([torch.sin(obs[:, 0] / 3) * 4, act[:, 0] * 10], 1)
    nxt = obs + signal + torch.tensor([0.5, 3.0]) * torch.randn((n, 2), generator=gen)
    cfg = DynamicsConfig(members=3, elites=2, hidden=(32, 32), head=head, max_epochs=40, batch_size=128, lr=3e-3)
    model = EnsembleDynamics(2, 1, cfg, seed=0)
    model.fit(obs, act, nxt)
    w = model.planning_weights()
    _, std = model.predict(obs[:500].expand(2, -1, -1), act[:500].expand(2, -1, -1), w)
    np.testing.assert_allclose(std.detach().mean((0, 1)).numpy(), [0.5, 3.0], rtol=0.3)


def test_the_authors_variance_terms_of_the_cmbpo_loss_by_hand():
    """Eq. 10 as written, then the authors' two terms (their `_mspe_loss`): the variance term scaled
    to `variance_loss_ratio` of the mean's MSE (one stopped factor for the batch) and a penalty on
    the mean squared log-variance; the factor carries no gradient."""
    mean = torch.tensor([[[1.0, 0.0]], [[0.0, 2.0]]])  # (E=2, N=1, D=2)
    logvar = torch.tensor([[[0.0, 1.0]], [[-1.0, 0.5]]], requires_grad=True)
    target = torch.zeros(1, 1, 2)
    err = (mean - target) ** 2
    var_err = (logvar.exp() - err) ** 2
    for ratio, penalty in ((0.0, 0.0), (0.05, 0.0), (0.05, 0.05)):
        cfg = DynamicsConfig(members=2, elites=2, hidden=(4,), head="cmbpo", variance_loss_ratio=ratio,
                             logvar_penalty=penalty)  # fmt: skip
        got = EnsembleDynamics(1, 1, cfg)._loss(mean, logvar, target)
        scale = ratio * err.mean() / var_err.mean() if ratio else 1.0
        want = err.mean((1, 2)) + scale * var_err.mean((1, 2)) + penalty * logvar.square().mean((1, 2))
        torch.testing.assert_close(got, want.detach())
        (grad,) = torch.autograd.grad(got.sum(), logvar)
        want_grad = scale * 2 * (logvar.exp() - err) * logvar.exp() / 2 + penalty * 2 * logvar / 2
        torch.testing.assert_close(grad, want_grad.detach())
    with pytest.raises(ConfigError, match="shape the cmbpo head's loss; head is 'gaussian'"):
        DynamicsConfig(head="gaussian", logvar_penalty=0.05)


def test_next_state_targets_regress_the_next_state_and_predict_the_change():
    """The RCE paper's loss ||s' - f(s, a)||: the members regress s' itself (their normalised
    targets have the next states' spread), and `predict` still returns the change s' - s."""
    gen = torch.Generator().manual_seed(0)
    obs, act = torch.rand((800, 1), generator=gen) * 20 - 10, torch.rand((800, 1), generator=gen) * 2 - 1
    nxt = obs + 0.1 * act
    for target in ("delta", "next_state"):
        cfg = DynamicsConfig(members=2, elites=2, hidden=(32, 32), head="deterministic", target=target,
                             max_epochs=60, lr=3e-3, batch_size=64)  # fmt: skip
        model = EnsembleDynamics(1, 1, cfg, seed=0)
        model.fit(obs, act, nxt)
        spread = float(model.target_norm.std[0])
        assert abs(spread - (0.058 if target == "delta" else 5.8)) / spread < 0.1  # delta ~ 0.1 U(-1, 1)
        x, a = obs[:50].expand(2, -1, -1), act[:50].expand(2, -1, -1)
        with torch.no_grad():
            change, _ = model.predict(x, a)
            regressed = model.target_norm.denormalize(model.forward_normalized(x, a)[0])
        torch.testing.assert_close(change, regressed - x if target == "next_state" else regressed)  # the change
        err = float((change.mean(0) - 0.1 * act[:50]).abs().mean())
        assert err < (0.01 if target == "delta" else 0.3), (target, err)  # and roughly the true one
    with pytest.raises(ConfigError, match="dynamics.target must be 'delta'"):
        from prudent.agents.cmbpo import CMBPOConfig

        CMBPOConfig(dynamics=DynamicsConfig(head="cmbpo", learn_reward=True, target="next_state"))


def test_a_fit_takes_the_newest_safe_samples_or_random_ones():
    """At most max_ratio safe samples per unsafe one: with safe_sample=newest the latest stored
    (the RCE authors' x0[-num0:]), otherwise a random draw of them."""
    safe = np.arange(40, dtype=np.float32).reshape(20, 2)  # row i holds 2i, 2i + 1: its age
    unsafe = np.full((3, 2), -1.0, np.float32)
    for rule in ("newest", "random"):
        clf = LightGBMCost(LightGBMCostConfig(max_ratio=2.0, safe_sample=rule), seed=0)
        clf.add(safe, np.zeros(20))
        clf.add(unsafe, np.ones(3))
        x, y = clf.training_set()
        assert y.tolist() == [0.0] * 6 + [1.0] * 3 and (x[6:] == -1).all()
        rows = sorted(int(r) for r in x[:6, 0] // 2)
        assert (rows == list(range(14, 20))) is (rule == "newest"), rows


def test_next_state_targets_keep_the_model_in_float32():
    """bfloat16 rounds a whole state by more than a step's change: refused when asked, and `auto`
    keeps float32 for such a model, in the fit and in planning."""
    from prudent.agents.mpc import MPCConfig, PlannerConfig

    with pytest.raises(ConfigError, match="whole states, whose bfloat16 rounding"):
        DynamicsConfig(head="deterministic", target="next_state", fit_dtype="bfloat16")
    with pytest.raises(ConfigError, match="whole states, whose bfloat16 rounding"):
        MPCConfig(dynamics=DynamicsConfig(head="deterministic", target="next_state"),
                  planner=PlannerConfig(dtype="bfloat16"))  # fmt: skip

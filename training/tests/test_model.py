import pytest
import torch

from stemmark_train.model import PRESETS, STRIDE, build_model, count_flops, parameter_count

#: Parameter counts of the presets: a change here changes the built-in model's architecture.
PARAMS = {"small": 180_217, "base": 528_953, "large": 1_005_905}


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_output_matches_input_size_and_range(preset):
    torch.manual_seed(0)
    m = build_model(preset).eval()
    for h, w in [(48, 80), (80, 48), (16, 16), (112, 48)]:
        assert h % STRIDE == 0 and w % STRIDE == 0
        x = torch.rand(2, 4, h, w)
        with torch.no_grad():
            y = m(x)
        assert y.shape == (2, 1, h, w)
        assert float(y.min()) >= 0.0 and float(y.max()) <= 1.0


def test_training_mode_forward_backward():
    m = build_model("small").train()
    y = m(torch.rand(2, 4, 48, 80))
    y.mean().backward()
    assert all(p.grad is not None for p in m.parameters())


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_parameter_count_is_stable(preset):
    assert parameter_count(build_model(preset)) == PARAMS[preset]


def test_flops_of_presets():
    # FLOPs scale with the pixel count (fully convolutional): count at 128 x 128, x 16 for 512 x 512.
    small = build_model("small")
    assert count_flops(small, 64, 64) * 4 == count_flops(small, 128, 128)
    g = {p: 16 * count_flops(build_model(p), 128, 128) / 1e9 for p in ("small", "base")}
    assert 1.5 <= g["base"] <= 3.0, g
    assert g["small"] < g["base"]


def test_untrained_output_starts_near_the_prior():
    m = build_model("base").eval()
    with torch.no_grad():
        y = m(torch.rand(1, 4, 64, 64))
    assert abs(float(y.mean()) - 0.05) < 0.01

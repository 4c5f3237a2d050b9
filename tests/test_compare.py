"""``rotcli compare`` and rotcli.ops.golden.compare on synthetic images: thresholds, exit codes, report."""

import json

import numpy as np
import pytest

from conftest import assert_one_error_line, run
from rotcli.cli.compare import summary_lines
from rotcli.ops.golden import compare
from rotcli.ops.render import images
from rotcli.records import CompareReport

H, W = 50, 80  # 4000 pixels: 1 pixel = 0.025 %


def _base():
    y, x = np.mgrid[0:H, 0:W]
    return np.stack([x / (W - 1), y / (H - 1), np.full((H, W), 0.5)], axis=2).astype(np.float32)


def _write(tmp_path, name, pixels):
    path = tmp_path / name
    images.write_rgb(path, pixels)
    return path


def _pair(tmp_path, changed):
    ref = _write(tmp_path, "ref.png", _base())
    act = _write(tmp_path, "act.png", changed)
    return ref, act


def _with_block(delta, pixels, channel=2):
    """The base image with ``pixels`` pixels (row 10 onwards, from x=5) changed by ``delta``.

    Channel 2 is 0.5 everywhere, so changes up to 0.5 are never clipped.
    """
    img = _base()
    flat = img.reshape(-1, 3)
    index = np.arange(pixels) + 10 * W + 5
    flat[index, channel] = np.clip(flat[index, channel] + delta, 0, 1)
    return img


def _json(result):
    return json.loads(result.stdout)


def test_identical_images_pass_with_a_full_report(tmp_path):
    ref, act = _pair(tmp_path, _base())
    result = run("compare", ref, act, "--json")
    assert result.code == 0, result.stderr
    report = _json(result)
    assert tuple(report) == compare.REPORT_KEYS == tuple(CompareReport.__annotations__)
    assert report["verdict"] == "pass"
    assert report["mean_error"] == 0.0 and report["max_error"] == 0.0 and report["psnr"] is None
    assert report["pixels"] == H * W and report["reference_size"] == [W, H]
    assert report["fail_threshold"] == compare.DEFAULTS["abs"].fail
    text = run("compare", ref, act)
    assert text.code == 0 and text.stdout.strip().endswith("PASS")


def test_renderer_noise_passes_without_warning(tmp_path):
    rng = np.random.default_rng(0)
    noisy = _base()
    mask = rng.random((H, W)) < 0.005
    noisy[mask] = np.clip(noisy[mask] + rng.choice([-2, 2], size=(mask.sum(), 3)) / 255, 0, 1)
    ref, act = _pair(tmp_path, noisy)
    result = run("compare", ref, act, "--json")
    assert result.code == 0 and result.stderr == ""
    report = _json(result)
    assert report["verdict"] == "pass" and report["pixels_over_warn"] == 0
    assert 0 < report["max_error"] <= 2.5 / 255 and report["psnr"] > 40


def test_failpercent_decides(tmp_path):
    # 40 pixels = 1 % changed by 0.5 (over the 0.25 default fail threshold)
    ref, act = _pair(tmp_path, _with_block(0.5, 40))
    result = run("compare", ref, act, "--json")
    assert result.code == 1
    report = _json(result)
    assert report["verdict"] == "fail" and report["pixels_over_fail"] == 40
    assert report["percent_over_fail"] == pytest.approx(1.0)
    assert report["max_error"] == pytest.approx(0.5, abs=1 / 255)
    assert 5 <= report["max_error_at"][0] < 45 and report["max_error_at"][1] == 10
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotcli: error: ") and "1% of pixels" in lines[0]
    assert run("compare", ref, act, "--failpercent", "1").code == 0  # 1 % is not more than 1 %
    assert run("compare", ref, act, "--failpercent", "0.99").code == 1


def test_fail_threshold_decides(tmp_path):
    ref, act = _pair(tmp_path, _with_block(0.3, 40))
    assert run("compare", ref, act).code == 1
    assert run("compare", ref, act, "--fail", "0.35", "--warnpercent", "5").code == 0
    assert run("compare", ref, act, "--fail", "0.29").code == 1


def test_warn_levels_exit_0_with_one_warning(tmp_path):
    # 2 % of pixels changed by 0.1: under the fail threshold, over warn (0.05) on more than 1 %
    ref, act = _pair(tmp_path, _with_block(0.1, 80))
    result = run("compare", ref, act, "--json")
    assert result.code == 0
    assert _json(result)["verdict"] == "warn" and _json(result)["pixels_over_warn"] == 80
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotcli: warning: ")
    quiet = run("compare", ref, act, "--warnpercent", "2")
    assert quiet.code == 0 and quiet.stderr == ""
    assert run("compare", ref, act, "--warn", "0.2").stderr == ""
    assert run("compare", ref, act, "--fail", "0.05").code == 1


def test_size_mismatch_fails_clearly(tmp_path):
    ref = _write(tmp_path, "ref.png", _base())
    act = _write(tmp_path, "act.png", _base()[:, :-1])
    result = run("compare", ref, act, "--json")
    assert result.code == 1
    report = _json(result)
    assert report["verdict"] == "fail" and report["mean_error"] is None
    assert report["actual_size"] == [W - 1, H] and report["reference_size"] == [W, H]
    assert "79x50" in result.stderr and "80x50" in result.stderr
    plain = run("compare", ref, act, "--diff", tmp_path / "d.png")
    assert_one_error_line(plain, 1)
    assert not (tmp_path / "d.png").exists()


def test_abs_diff_image_scales_by_the_fail_threshold(tmp_path):
    ref, act = _pair(tmp_path, _with_block(-0.125, 10, channel=2))
    diff = tmp_path / "diff.png"
    assert run("compare", ref, act, "--diff", diff).code == 0
    d = images.read_rgb(diff)
    assert d.shape == (H, W, 3)
    assert d[10, 5, 2] == pytest.approx(0.5, abs=2 / 255)  # 0.125 / 0.25
    assert d[10, 5, :2].max() == 0 and d[0, 0].max() == 0
    assert np.count_nonzero(d.max(axis=2)) == 10


def test_flip_metric(tmp_path):
    ref, same = _pair(tmp_path, _base())
    result = run("compare", ref, same, "--metric", "flip", "--json")
    assert result.code == 0 and _json(result)["metric"] == "flip" and _json(result)["max_error"] == 0.0
    changed = _write(tmp_path, "changed.png", _with_block(0.9, 200))
    diff = tmp_path / "flip.png"
    result = run("compare", ref, changed, "--metric", "flip", "--json", "--diff", diff)
    assert result.code == 1
    report = _json(result)
    assert report["fail_threshold"] == compare.DEFAULTS["flip"].fail
    assert 0.2 < report["max_error"] <= 1.0 and report["pixels_over_fail"] >= 100
    heat = images.read_rgb(diff)
    assert heat.shape == (H, W, 3)
    assert heat[10, 20].sum() > heat[40, 60].sum()  # hot where changed, dark elsewhere


def test_alpha_is_composited_and_exr_is_read_as_srgb(tmp_path):
    import OpenImageIO as oiio

    rgb = _base()
    alpha = np.where(np.arange(W) < W // 2, 1.0, 0.5).astype(np.float32)[None, :, None].repeat(H, axis=0)
    rgba = np.concatenate([rgb, alpha], axis=2)
    buf = oiio.ImageBuf(np.ascontiguousarray(rgba))
    buf.specmod().attribute("oiio:UnassociatedAlpha", 1)  # store these values as straight alpha
    png = tmp_path / "rgba.png"
    assert buf.write(str(png))
    expected = _write(tmp_path, "over-black.png", rgb * alpha)
    assert run("compare", expected, png, "--fail", "0.01", "--failpercent", "0").code == 0
    over_white = images.read_rgb(png, background=(1.0, 1.0, 1.0))
    assert np.allclose(over_white, rgb * alpha + (1 - alpha), atol=1 / 255)
    exr = tmp_path / "same.exr"
    images.write_rgb(exr, rgb)
    ref = _write(tmp_path, "same.png", rgb)
    result = run("compare", ref, exr, "--json")
    assert result.code == 0 and _json(result)["max_error"] < 1.5 / 255


def test_input_and_usage_errors(tmp_path):
    ref = _write(tmp_path, "ref.png", _base())
    assert_one_error_line(run("compare", ref, tmp_path / "missing.png"), 3)
    (tmp_path / "junk.png").write_bytes(b"not an image")
    assert_one_error_line(run("compare", ref, tmp_path / "junk.png"), 3)
    for args in (
        ["--fail", "-0.1"],
        ["--failpercent", "101"],
        ["--warnpercent", "-1"],
        ["--metric", "ssim"],
        ["--diff", tmp_path / "d.gif"],
    ):
        assert_one_error_line(run("compare", ref, ref, *args), 2)


def test_library_thresholds_and_report():
    limits = compare.thresholds("abs", fail=0.4, failpercent=0.2)
    assert limits.fail == 0.4 and limits.warn == compare.DEFAULTS["abs"].warn
    base = _base()
    report = compare.compare_arrays(base, _with_block(0.45, 4), limits)
    assert report.passed and report.verdict == "pass" and report.pixels_over_fail == 4
    assert report.percent_over_fail == pytest.approx(0.1)
    assert "matches" in report.message
    assert summary_lines(report.to_dict())[-1] == "PASS"

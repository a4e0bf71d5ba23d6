"""Camera-native image encodings (offroadlib.data.adapters.raw_images): Bayer mosaics checked against mosaics sampled
by hand (each pattern, 8 and 16 bit, both byte orders), packed YUV 4:2:2 against BT.601's known colours, and a bag
of Bayer frames imported end to end."""
from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from offroadlib.data.adapters import ros_msgs as rm
from offroadlib.data.adapters.raw_images import BAYER, decode_bayer, decode_yuv422

from bag_fixtures import mosaic, write_bag


def _smooth(h: int = 24, w: int = 32) -> np.ndarray:
    """A colour image of linear ramps (bilinear demosaicing recovers it up to rounding away from the edge)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    return np.stack([40 + 6 * x, 200 - 5 * y, 30 + 3 * x + 2 * y], -1).clip(0, 255).astype(np.uint8)


@pytest.mark.parametrize("pattern", sorted(BAYER))
def test_each_bayer_pattern_recovers_the_image_it_sampled(pattern):
    img = _smooth()
    out = rm.decode_image(NS(encoding=f"bayer_{pattern}8", height=24, width=32, step=32,
                             data=mosaic(img, pattern).ravel()))
    assert out.shape == img.shape and out.dtype == np.uint8
    err = np.abs(out.astype(int) - img.astype(int))[2:-2, 2:-2]
    assert err.max() <= 2, err.max()
    # the pattern matters: the other patterns' decoders put the colours elsewhere
    for other in set(BAYER) - {pattern}:
        wrong = decode_bayer(mosaic(img, pattern), f"bayer_{other}8", 24, 32)
        assert np.abs(wrong.astype(int) - img.astype(int))[2:-2, 2:-2].mean() > 10


@pytest.mark.parametrize("big", [False, True])
def test_16_bit_bayer_keeps_the_top_byte_in_either_byte_order(big):
    img = _smooth()
    m8 = mosaic(img, "grbg")
    m16 = (m8.astype(np.uint16) << 8) | 0x5A  # low byte noise is dropped
    data = m16.astype(">u2" if big else "<u2").tobytes()
    pad = np.zeros((24, 8), np.uint8)  # row padding after the 64 bytes of samples
    rows = np.concatenate([np.frombuffer(data, np.uint8).reshape(24, 64), pad], 1)
    out = rm.decode_image(NS(encoding="bayer_grbg16", height=24, width=32, step=72, data=rows.ravel(),
                             is_bigendian=int(big)))
    assert np.array_equal(out, decode_bayer(m8, "bayer_grbg8", 24, 32))


def test_bayer_and_yuv_refuse_what_they_cannot_decode():
    with pytest.raises(ValueError, match="even width and height"):
        rm.decode_image(NS(encoding="bayer_rggb8", height=3, width=4, step=4, data=np.zeros(12, np.uint8)))
    with pytest.raises(ValueError, match="not one of"):
        rm.decode_image(NS(encoding="bayer_rgbg8", height=2, width=2, step=2, data=np.zeros(4, np.uint8)))
    with pytest.raises(ValueError, match="even width"):
        rm.decode_image(NS(encoding="yuv422", height=1, width=3, step=6, data=np.zeros(6, np.uint8)))
    with pytest.raises(ValueError, match="yuv422"):  # the unsupported-encoding message lists them
        rm.decode_image(NS(encoding="nv12", height=2, width=2, step=2, data=np.zeros(6, np.uint8)))


def test_yuv422_known_colours_and_byte_orders():
    # BT.601 video range: (Y, Cb, Cr) of white, black, red, green, blue
    known = {(235, 128, 128): (255, 255, 255), (16, 128, 128): (0, 0, 0), (81, 90, 240): (255, 0, 0),
             (145, 54, 34): (0, 255, 0), (41, 240, 110): (0, 0, 255)}
    for (y, cb, cr), rgb in known.items():
        uyvy = np.array([[cb, y, cr, y]], np.uint8)
        yuyv = np.array([[y, cb, y, cr]], np.uint8)
        for enc, px in (("yuv422", uyvy), ("yuv422_yuy2", yuyv)):
            out = rm.decode_image(NS(encoding=enc, height=1, width=2, step=4, data=px.ravel()))
            assert np.abs(out.astype(int) - np.array(rgb)).max() <= 3, (enc, y, cb, cr, out.tolist())
    # the two luma samples of a pair go to their own pixels, in order
    out = decode_yuv422(np.array([[235, 128, 16, 128]], np.uint8), "yuv422_yuy2", 1, 2)
    assert out[0, 0].tolist() == [255, 255, 255] and out[0, 1].tolist() == [0, 0, 0]


def test_a_bag_of_bayer_frames_imports_to_the_demosaiced_frames(tiny_drive, tmp_path, capsys):
    from offroadlib.cli import main
    from offroadlib.data.manifest import load_manifest

    man, _ = tiny_drive
    src = load_manifest(man)
    bag = write_bag(man, tmp_path / "drive.bag", encoding="bayer_rggb8")
    out = tmp_path / "imp" / "m.yaml"
    assert main(["import", "rosbag", "--bag", str(bag), "--image-topic", "/camera/image", "--out", str(out)]) == 0
    m = load_manifest(out)
    assert len(m.frames) == len(src.frames)
    for f, g in zip(m.frames, src.frames):
        a, b = m.load_image(f), src.load_image(g)
        assert np.array_equal(a, decode_bayer(mosaic(b, "rggb"), "bayer_rggb8", *b.shape[:2]))
        assert np.abs(a.astype(int) - b.astype(int)).mean() < 6  # measured 2.6-2.7 (a wrong pattern: 15-19)


def test_sixteen_bit_samples_of_fewer_bits_scale_by_their_top_eight():
    from offroadlib.data.adapters.raw_images import scale16

    v = np.arange(4096, dtype=np.uint16)
    assert np.array_equal(scale16(v, 12), (np.arange(4096) // 16).astype(np.uint8))
    assert np.array_equal(scale16(v, 16), np.zeros(4096, np.uint8) + (np.arange(4096) >> 8).astype(np.uint8))
    with pytest.raises(ValueError, match="4096 exceeds the 12-bit range"):
        scale16(np.array([4096], np.uint16), 12)
    with pytest.raises(ValueError, match="must be 9-16"):
        scale16(v, 8)
    # a mono16 message of 12-bit data and a 16-bit Bayer mosaic, at bits=12
    g = np.arange(12 * 8, dtype=np.uint16).reshape(12, 8) * 40  # 0..3800
    data = g.astype("<u2").view(np.uint8).ravel()
    out = rm.decode_image(NS(encoding="mono16", height=12, width=8, step=16, data=data, is_bigendian=0), 12)
    assert np.array_equal(out[..., 0], (g >> 4).astype(np.uint8)) and np.array_equal(out[..., 2], out[..., 0])
    img = _smooth()
    m16 = (mosaic(img, "rggb").astype(np.uint16) << 4) | 0x7  # 12-bit samples whose top 8 are the 8-bit mosaic
    out = rm.decode_image(NS(encoding="bayer_rggb16", height=24, width=32, step=64, is_bigendian=0,
                             data=m16.astype("<u2").view(np.uint8).ravel()), 12)
    assert np.array_equal(out, decode_bayer(mosaic(img, "rggb"), "bayer_rggb8", 24, 32))
    for msg in (NS(encoding="rgb8", height=1, width=1, step=3, data=np.zeros(3, np.uint8)),
                NS(format="png", data=np.zeros(3, np.uint8))):
        with pytest.raises(ValueError, match="is for raw 16-bit images"):
            rm.decode_image(msg, 12)


def test_a_bag_of_twelve_bit_frames_says_so_and_imports_with_bit_depth(tiny_drive, tmp_path, capsys):
    from offroadlib.cli import main
    from offroadlib.data.manifest import load_manifest

    from bag_fixtures import twelve_bit

    man, _ = tiny_drive
    src = load_manifest(man)
    bag = write_bag(man, tmp_path / "drive.bag", encoding="mono16")
    args = ["import", "rosbag", "--bag", str(bag), "--image-topic", "/camera/image"]
    assert main(args + ["--out", str(tmp_path / "a" / "m.yaml")]) == 0
    said = capsys.readouterr().out
    assert "note: the 16-bit images hold values up to" in said and "--bit-depth 12" in said, said
    dark = load_manifest(tmp_path / "a" / "m.yaml")
    assert main(args + ["--out", str(tmp_path / "b" / "m.yaml"), "--bit-depth", "12"]) == 0
    assert "--bit-depth" not in capsys.readouterr().out
    m = load_manifest(tmp_path / "b" / "m.yaml")
    for f, d, g in zip(m.frames, dark.frames, src.frames):
        v = twelve_bit(src.load_image(g))
        assert np.array_equal(m.load_image(f)[..., 0], (v >> 4).astype(np.uint8))  # the frame's grey, back
        assert np.array_equal(dark.load_image(d)[..., 0], (v >> 8).astype(np.uint8))  # the top byte: <= 15
    assert main(args + ["--out", str(tmp_path / "c" / "m.yaml"), "--bit-depth", "10"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exceeds the 10-bit range" in err and "message 0" in err, err

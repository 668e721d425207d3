"""The unrolled MSAA resolve shader against the loop over a uniform sample count it replaces:
the same resolved bytes on rendered frames of the paper field, at 2, 4 and 8 samples.

Uses ``sim.world`` only to build the paper field's scene (the sensors package never imports sim).
"""

from pathlib import Path

import numpy as np
import pytest

from sensors.camera import CameraModel, look_at
from sensors.errors import SensorValueError
from sensors.render import _RESOLVE_FS, _RESOLVE_VS, Scene, resolve_shader


@pytest.fixture(scope="module")
def items():
    from sim.scenario import load_scenario
    from sim.world import build_field

    field, _ = build_field(load_scenario(Path(__file__).parents[2] / "scenarios"
                                         / "paper_field.toml"))
    return field.render_items()


@pytest.mark.parametrize("msaa", [2, 4, 8])
def test_unrolled_resolve_gives_the_loop_s_bytes(ctx, items, msaa):
    scene = Scene(items, msaa=msaa, ctx=ctx)
    try:
        if scene.msaa != msaa:
            pytest.skip(f"the context supports {scene.msaa} samples, not {msaa}")
        assert "for (" not in resolve_shader(msaa) and "for (" in _RESOLVE_FS
        loop = ctx.program(vertex_shader=_RESOLVE_VS, fragment_shader=_RESOLVE_FS)
        loop_vao = ctx.vertex_array(loop, [(scene._tri_buf, "2f", "in_pos")])
        cam = CameraModel.xcd_x710cr().with_size(320, 240)
        for eye in [(-120.0, -60.0, 90.0), (20.0, -40.0, 12.0), (60.0, 30.0, 4.0)]:
            pose = look_at(np.array(eye), np.array([10.0, 0.0, 0.5]))
            fast = scene.render(pose, cam, ids=False).rgb
            tgt = scene._targets[cam]
            fast_bytes = tgt.resolve_fbo.read(components=4)
            # resolve the same samples again with the loop
            tgt.msaa_fbo.color_attachments[0].use(0)
            loop["samples"].value = scene.msaa
            tgt.resolve_fbo.use()
            loop_vao.render(scene._mgl.TRIANGLES)
            scene.finish()
            assert tgt.resolve_fbo.read(components=4) == fast_bytes
            assert fast.std() > 0  # a real picture, not a cleared buffer
        loop_vao.release()
        loop.release()
    finally:
        scene.release()


def test_resolve_shader_refuses_bad_counts():
    for bad in (0, -1, 2.0, "4"):
        with pytest.raises(SensorValueError, match="samples"):
            resolve_shader(bad)

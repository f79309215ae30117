"""``Session(scene, width=..., height=...)`` on every scene (issue 13, task 2).

Mitsuba refuses ``-D width=...`` for a scene that declares no ``<default name="width">``
("unused parameters"); the Session sets the film size of such a scene itself. Scenes that do
declare them get the value through their own parameter, as before.
"""

from __future__ import annotations

import pytest
from conftest import ROOT

import mi_shadeedit as se
from mi_shadeedit.scenes_path import bundled_names

PLY = ROOT / "scenes" / "meshes" / "uvsphere.ply"

#: The README's kind of scene: a fixed film size, no <default> at all.
NO_DEFAULTS = f"""<scene version="3.0.0">
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world"><lookat origin="0, -4, 1" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <film type="hdrfilm"><integer name="width" value="40"/>
            <integer name="height" value="30"/></film>
    </sensor>
    <shape type="ply" id="ball">
        <string name="filename" value="{PLY}"/>
        <bsdf type="shadeedit"/>
    </shape>
    <emitter type="directional"><vector name="direction" value="1, 1.5, -1"/></emitter>
</scene>
"""


@pytest.fixture
def plain_scene(tmp_path):
    path = tmp_path / "plain.xml"
    path.write_text(NO_DEFAULTS)
    return path


def test_a_scene_without_defaults_takes_width_and_height(plain_scene):
    assert se.Session(plain_scene).resolution == (40, 30)
    s = se.Session(plain_scene, width=24, height=12)
    assert s.resolution == (24, 12)
    assert s.render(spp=1).shape == (12, 24, 3)
    # One of them alone keeps the other; strings (as -D gives them) are numbers too.
    assert se.Session(plain_scene, width="20").resolution == (20, 30)
    assert se.Session(plain_scene, height=10).resolution == (40, 10)


def test_a_scene_with_one_default(tmp_path):
    path = tmp_path / "half.xml"
    path.write_text(NO_DEFAULTS.replace('<scene version="3.0.0">', '<scene version="3.0.0">'
                                        '<default name="width" value="50"/>')
                    .replace('name="width" value="40"', 'name="width" value="$width"'))
    assert se.Session(path).resolution == (50, 30)
    assert se.Session(path, width=16, height=8).resolution == (16, 8)


def test_other_unknown_parameters_are_still_refused(plain_scene):
    with pytest.raises(se.ShadeEditError, match="no <default> parameter for ks=0.5"):
        se.Session(plain_scene, width=16, ks=0.5)


def test_load_file_takes_the_size_too(plain_scene):
    scene = se.load_file(plain_scene, width=18, height=14)
    assert tuple(scene.sensors()[0].film().crop_size()) == (18, 14)


@pytest.mark.parametrize("name", [n for n in bundled_names() if n.endswith(".xml")])
def test_every_bundled_scene(name):
    s = se.Session(name, width=20, height=10)
    assert s.resolution == (20, 10)
    assert s.render(spp=1).shape == (10, 20, 3)


@pytest.mark.parametrize("width, height, words", [
    (0, 10, "image width"),
    (10, 20000, "image height"),
    ("ten", 10, "image width"),
    (10.5, 10, "image width"),
    (16384, 16384, "2**26"),
])
def test_bad_sizes_are_refused_before_loading(plain_scene, width, height, words):
    with pytest.raises(se.ShadeEditError, match=words.replace("*", r"\*")):
        se.Session(plain_scene, width=width, height=height)

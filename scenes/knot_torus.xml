<?xml version="1.0" encoding="utf-8"?>
<!--
  Two editable objects sharing one material (<ref>), under path tracing: a (2, 3) torus knot
  and a torus (genus 1) beside it on a floor, lit by a rectangular area light so that each
  casts a soft shadow on the floor and on the other. Each has its own edit stack; an edit
  file names the shape each edit belongs to:

    shadeedit render knot_torus --edits scenes/knot_torus_edits.json -o pair.png

  Regenerate the meshes with `python -m mi_shadeedit.geometry.generate torus
  scenes/meshes/torus.ply` (and `knot`).
-->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="480"/>
    <default name="height" value="320"/>
    <default name="azimuth" value="0"/>
    <default name="elevation" value="0"/>
    <default name="kd" value="0.5"/>
    <default name="ks" value="0.5"/>
    <default name="n" value="60"/>
    <default name="radiance" value="10"/>
    <default name="max_depth" value="4"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="34"/>
        <transform name="to_world">
            <lookat origin="0, -7, 2.6" target="0, 0, 0.5" up="0, 0, 1"/>
            <rotate x="-1" angle="$elevation"/>
            <rotate z="1" angle="$azimuth"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <string name="pixel_format" value="rgb"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <bsdf type="shadeedit" id="glaze">
        <rgb name="kd" value="$kd"/>
        <rgb name="ks" value="$ks"/>
        <float name="exponent" value="$n"/>
        <string name="normalization" value="energy"/>
    </bsdf>

    <shape type="ply" id="knot">
        <string name="filename" value="meshes/knot.ply"/>
        <transform name="to_world">
            <scale value="0.33"/>
            <translate value="-0.95, -0.1, 0.58"/>
        </transform>
        <ref id="glaze"/>
    </shape>

    <shape type="ply" id="torus">
        <string name="filename" value="meshes/torus.ply"/>
        <transform name="to_world">
            <scale value="0.6"/>
            <rotate x="1" angle="75"/>
            <rotate z="1" angle="-25"/>
            <translate value="0.85, 0.45, 0.9"/>
        </transform>
        <ref id="glaze"/>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="8"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5, 0.45, 0.4"/>
        </bsdf>
    </shape>

    <!-- From the upper left and in front: the knot's shadow falls towards the torus. -->
    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.8"/>
            <lookat origin="-4, -3, 4.5" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$radiance"/>
        </emitter>
    </shape>

    <emitter type="constant">
        <rgb name="radiance" value="0.04"/>
    </emitter>
</scene>

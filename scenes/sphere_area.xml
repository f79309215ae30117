<?xml version="1.0" encoding="utf-8"?>
<!--
  Past the paper: the same sphere and edits under full global illumination. Path tracing, a
  rectangular area light (soft shadow on a floor), a dim environment, and the `energy`
  normalisation so the material is physical. Render it with the demo's edit:

    shadeedit render scenes/sphere_area.xml --edits scenes/fig1_edits.json -o area.png
-->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="384"/>
    <default name="height" value="384"/>
    <default name="azimuth" value="0"/>
    <default name="elevation" value="0"/>
    <default name="distance" value="4.5"/>
    <default name="fov" value="30"/>
    <default name="kd" value="0.5"/>
    <default name="ks" value="0.5"/>
    <default name="n" value="60"/>
    <default name="radiance" value="8"/>
    <default name="max_depth" value="4"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="$fov"/>
        <transform name="to_world">
            <lookat origin="0, -$distance, 0" target="0, 0, 0" up="0, 0, 1"/>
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

    <shape type="ply" id="sphere">
        <string name="filename" value="meshes/uvsphere.ply"/>
        <bsdf type="shadeedit">
            <rgb name="kd" value="$kd"/>
            <rgb name="ks" value="$ks"/>
            <float name="exponent" value="$n"/>
            <string name="normalization" value="energy"/>
        </bsdf>
    </shape>

    <!-- Light from the upper left, in front, like the directional light of sphere.xml. -->
    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.6"/>
            <lookat origin="-2, -2.5, 2.5" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$radiance"/>
        </emitter>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="5"/>
            <translate value="0, 0, -1"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5, 0.45, 0.4"/>
        </bsdf>
    </shape>

    <emitter type="constant">
        <rgb name="radiance" value="0.05"/>
    </emitter>
</scene>

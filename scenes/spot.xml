<?xml version="1.0" encoding="utf-8"?>
<!--
  A real mesh with UV seams and no normals in its file: Keenan Crane's Spot (CC0), shaded with
  the shadeedit material under one directional light, as in the paper. Drag its highlight:

    shadeedit render spot --edits scenes/spot_edits.json -o spot.png

  The mesh is y-up in its own file; <rotate> stands it on the z-up world (edits stay in the
  file's coordinates, so they follow the cow wherever the scene puts it).
-->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="width" value="384"/>
    <default name="height" value="384"/>
    <default name="light" value="-1, 1.2, -0.8"/>
    <default name="irradiance" value="1.0"/>
    <default name="azimuth" value="0"/>
    <default name="elevation" value="0"/>
    <default name="distance" value="4.2"/>
    <default name="fov" value="32"/>
    <default name="kd" value="0.6"/>
    <default name="ks" value="0.4"/>
    <default name="n" value="40"/>
    <default name="normalization" value="paper"/>

    <integrator type="direct">
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="0"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="$fov"/>
        <transform name="to_world">
            <lookat origin="0, -$distance, 0.3" target="0, 0, 0.1" up="0, 0, 1"/>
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

    <shape type="obj" id="spot">
        <string name="filename" value="meshes/spot.obj"/>
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <rotate z="1" angle="150"/>
        </transform>
        <bsdf type="shadeedit">
            <rgb name="kd" value="$kd"/>
            <rgb name="ks" value="$ks"/>
            <float name="exponent" value="$n"/>
            <string name="normalization" value="$normalization"/>
        </bsdf>
    </shape>

    <emitter type="directional">
        <vector name="direction" value="$light"/>
        <rgb name="irradiance" value="$irradiance"/>
    </emitter>
</scene>

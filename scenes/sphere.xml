<?xml version="1.0" encoding="utf-8"?>
<!--
  The paper's setting: a sphere (UV-sphere mesh, unit radius in its own coordinates) with the
  shadeedit material, one directional light and a perspective camera. Every <default> can be
  overridden: `shadeedit render scenes/sphere.xml -D azimuth=40 -D ks=0.6`.

  Generate the mesh again with: python -m mi_shadeedit.geometry.uvsphere scenes/meshes/uvsphere.ply
-->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="width" value="384"/>
    <default name="height" value="384"/>
    <!-- Direction the light travels (from upper left, in front). -->
    <default name="light" value="1, 1.5, -1"/>
    <default name="irradiance" value="1.0"/>
    <!-- Camera orbit around the sphere: degrees about the vertical (z) and above the equator. -->
    <default name="azimuth" value="0"/>
    <default name="elevation" value="0"/>
    <default name="distance" value="4.5"/>
    <default name="fov" value="30"/>
    <default name="kd" value="0.6"/>
    <default name="ks" value="0.4"/>
    <default name="n" value="30"/>
    <default name="normalization" value="paper"/>

    <integrator type="direct">
        <!-- One directional light: emitter samples alone are exact and cost half. -->
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="0"/>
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
            <string name="normalization" value="$normalization"/>
        </bsdf>
    </shape>

    <emitter type="directional">
        <vector name="direction" value="$light"/>
        <rgb name="irradiance" value="$irradiance"/>
    </emitter>

</scene>

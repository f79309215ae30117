<?xml version="1.0" encoding="utf-8"?>
<!--
  scenes/sphere.xml with the whole scene moved by one similarity transform (rotate 90 degrees
  about z, scale 1.5, translate): camera, light and sphere alike. Renders must be identical,
  and object-space edits must stay on the sphere.
-->
<scene version="3.0.0">
    <default name="width" value="96"/>
    <default name="height" value="96"/>
    <integrator type="direct">
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="0"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world">
            <!-- The original camera moved by the same transform (cameras may not scale). -->
            <lookat origin="7.75, 2, 0.5" target="1, 2, 0.5" up="0, 0, 1"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <string name="pixel_format" value="rgb"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="ply" id="sphere">
        <string name="filename" value="../../scenes/meshes/uvsphere.ply"/>
        <transform name="to_world">
            <rotate z="1" angle="90"/>
            <scale value="1.5"/>
            <translate value="1, 2, 0.5"/>
        </transform>
        <bsdf type="shadeedit"/>
    </shape>
    <emitter type="directional">
        <!-- (1, 1.5, -1) rotated by 90 degrees about z. -->
        <vector name="direction" value="-1.5, 1, -1"/>
    </emitter>
</scene>

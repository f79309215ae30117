<?xml version="1.0" encoding="utf-8"?>
<!-- A valid scene whose sphere uses Mitsuba's own diffuse: nothing to edit. -->
<scene version="3.0.0">
    <sensor type="perspective">
        <transform name="to_world">
            <lookat origin="0, -4.5, 0" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="32"/>
            <integer name="height" value="32"/>
        </film>
    </sensor>
    <shape type="ply">
        <string name="filename" value="../../scenes/meshes/uvsphere.ply"/>
        <bsdf type="diffuse"/>
    </shape>
    <emitter type="directional">
        <vector name="direction" value="1, 1.5, -1"/>
    </emitter>
</scene>

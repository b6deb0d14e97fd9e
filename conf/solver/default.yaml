# Default accuracy: what the README's timings and the reproduction report use.
preset: default
# interface: graded tip layers (elastocap.pillars.interface.PRESETS['default'])
mesh_size: 0.12
continuation_steps: 1

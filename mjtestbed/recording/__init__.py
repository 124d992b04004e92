"""rerun recordings of episodes and the viewers that show them.

- :mod:`.recorder`: the recording itself (an explicit rerun stream: the scene once, each tick's
  manifest, poses, trails and scalars), its completeness marker, and reading it back;
- :mod:`.viewer`: the rerun viewer as a child process (native or in a browser), which dies
  with this process.
"""

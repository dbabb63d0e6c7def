"""Readers and writers of motion files, one module per format.

- :mod:`.v3d`: the Visual3D export of the AADL dataset (``<trial>._V3D.c3d.txt``, read and write);
- :mod:`.seed`: the reference pipeline's ``.smoothFrames.txt``, ``.joints.txt`` and tool frames;
- :mod:`.table`: our own CSV and Parquet of a :class:`~humrep_lab.motion.trajectory.Trajectory`;
- :mod:`.asf_amc`, :mod:`.c3d`: skeleton (ASF/AMC) and marker (C3D) sources.

Every reader raises :class:`humrep_lab.errors.InputFormatError` naming file, line, field and
what was expected; :func:`humrep_lab.motion.io.read_trajectory` dispatches by file name.
"""

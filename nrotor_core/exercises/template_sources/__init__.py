"""The sources of the exercise templates (:mod:`nrotor_core.exercises.templates` fills and writes them).

Each is a valid Python file on its own, as a student receives it: the functions to write
raise ``NotImplementedError``. Nothing imports them; the regions between ``# >>> name`` and
``# <<< name`` lines are replaced from the chosen preset.
"""

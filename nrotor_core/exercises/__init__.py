"""The course's exercises in the lab (issue 16): students write the equations of motion and a controller.

Modules, bottom to top: ``loader`` (load a student's file, call its functions with one-line
messages), ``params`` (what ``params`` holds), ``diagnosis`` (the reference model in pieces and
the mistakes planted into it), ``compiled`` (a Numba variant), ``eom_check``.
"""

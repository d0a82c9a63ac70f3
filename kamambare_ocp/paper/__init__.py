"""The paper's closed forms (Potts & da Cruz 2011), kept to check the DH model.

Nothing on the solver's path imports this package: the stages use the DH chain
(:mod:`kamambare_ocp.kinematics`), the clinging inverse kinematics of
:mod:`kamambare_ocp.stance` and the least-squares IK of :mod:`kamambare_ocp.workspace`; the
tests check those against the closed forms here (``ik``: the paper's inverse kinematics of a
leg in the air, of a clinging leg and of the platform, eqs. 1-34, and a damped least-squares
IK as an independent numerical reference).
"""

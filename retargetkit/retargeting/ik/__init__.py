"""What every IK retargeter shares, whatever its solver: the IK configuration and its validation
(:mod:`.config`), the per-frame loop with its output guards (:class:`.base.IKRetargeter`), the
target tasks and the velocity projection's task metric (:mod:`.base`, :mod:`.tasks`), the
frame sites of the MuJoCo model (:mod:`.model`) and the linearised self-collision rows
(:mod:`.collisions`). The mink and placo plugins add only their solver."""

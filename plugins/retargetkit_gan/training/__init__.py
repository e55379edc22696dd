"""Training the gan model (``retargetkit train``, :mod:`retargetkit_gan.train`), one job a module:

``config`` the typed training file; ``datasets`` the human/robot windows and validation clips;
``trainer`` the step and the loop; ``history`` the discriminators' fake pool; ``schedule`` the
learning rate; ``ema`` the weight average; ``validation`` the held-out errors; ``logs`` the CSV
files; ``state`` the checkpoint files and resuming.
"""

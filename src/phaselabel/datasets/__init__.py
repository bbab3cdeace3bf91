"""Dataset adapters: every source produces :class:`phaselabel.episode.Episode` records (design §1, §6).

One module per source; :mod:`phaselabel.datasets.synthetic` generates scripted episodes with exact ground truth.
"""

"""pfemkit-tresca: an example third-party material plugin (Tresca with a tension cut-off).

Nothing is imported here: pfemkit loads `pfemkit_tresca.tresca_cutoff` through its entry
point only when a scene names the material.
"""

"""What every stage shares: errors, the manifest, atomic files and provenance, the processed
layout, the pose-table schema and its helpers, rigid frames, and the worker threads.

Nothing here imports a stage; every stage may import from here.
"""

"""Ingest stage: raw lab logs (bags, QTM exports, CSV) in, typed pose and load-cell tables out.

The bag readers live in :mod:`pipeline.ingest.bags` (opening in ``bag_open``, bulk raw
access in ``bag_bulk``, vectorised decoding in ``bag_decode``, synthetic bags in
``bag_write``); pose-table assembly shared by every mocap reader in
:mod:`pipeline.ingest.pose`.
Nothing is imported here: a stage that needs one reader imports that module alone.
"""


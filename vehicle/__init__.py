"""Shared types, frame conventions and airframe parameters.

Every other package (``mixer``, ``sitl``, ``fc``, ``mavlink_bridge``) may import
this one; it imports none of them.
"""

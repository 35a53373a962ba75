"""Fault injection for the node graph: network namespaces, veth links, nftables loss, split solves.

May import the standard library and lca_ros's launcher and graph helpers; nothing imports it back.
"""

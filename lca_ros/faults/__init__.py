"""Fault injection on real node processes: node faults and hostile input (:mod:`.trials`, :mod:`.hostile`), two hosts
as network namespaces with nftables loss (:mod:`.netns`,
                                          :mod:`.split`), the report of ``lca-ros faults`` (:mod:`.report`).
It may import the API (the launcher), the nodes' message helpers and the transport; nothing but the CLI imports it.
"""

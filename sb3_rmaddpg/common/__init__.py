"""Pieces shared by the multi-agent algorithms: env adapters, buffers, networks, action codecs."""

"""What crosses the edge of the library: messages, recordings, files of demonstrations, a person's drawings.

* :mod:`~imitlang.io.protocol`: the messages between the roles (pydantic), and their keys;
* :mod:`~imitlang.io.recording`: Rerun recordings, written step by step and read back as arrays;
* :mod:`~imitlang.io.demonstration_files`: demonstrations from ``.npz``, CSV or JSON Lines files;
* :mod:`~imitlang.io.teaching`: a person's drawings and sounds, and the taught data set.

Only this layer and :mod:`imitlang.services` import Rerun (and Zenoh and aiohttp, the services).
"""

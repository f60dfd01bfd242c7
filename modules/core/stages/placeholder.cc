namespace percept {}

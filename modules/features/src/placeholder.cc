namespace percept::features {}

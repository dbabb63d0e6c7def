/PROG  ROS_STYLE
/ATTR
OWNER       = MNEDITOR;
COMMENT     = "r3";
PROG_SIZE   = 1289;
CREATE      = DATE 12-10-02  TIME 12:08:46;
MODIFIED    = DATE 14-03-27  TIME 10:14:02;
FILE_NAME   = ;
VERSION     = 0;
LINE_COUNT  = 3;
MEMORY_SIZE = 1645;
PROTECT     = READ_WRITE;
TCD:  STACK_SIZE    = 0,
      TASK_PRIORITY = 50,
      TIME_SLICE    = 0,
      BUSY_LAMP_OFF = 0,
      ABORT_REQUEST = 0,
      PAUSE_REQUEST = 7;
DEFAULT_GROUP   = 1,*,*,*,*;
CONTROL_CODE    = 00000000 00000000;
/APPL
/MN
   1:  ! ROS-Industrial style loop ;
   2:  ! (hand-written test sample) ;
   3:  R[1:ROS-I spd]=20    ;
   4:  R[2:ROS-I cnt]=50    ;
   5:  F[1:ROS-I rdy]=(ON) ;
   6:  UFRAME_NUM=0 ;
   7:  UTOOL_NUM=1 ;
   8:J P[1:home] 20% FINE    ;
   9:   ;
  10:  LBL[1:loop] ;
  11:  WAIT R[3:ROS-I flag]<>0    ;
  12:J PR[1:ROS-I cur pos] R[1:ROS-I spd]% CNT R[2:ROS-I cnt]    ;
  13:  R[3:ROS-I flag]=0    ;
  14:  IF R[4:ROS-I stop]=1,JMP LBL[2] ;
  15:  JMP LBL[1] ;
  16:  LBL[2:done] ;
  17:J P[2] 50% CNT100 ACC80    ;
  18:L P[3] 250mm/sec CNT0 Wjnt    ;
  19:  WAIT   0.50(sec) ;
  20:  CALL ROS_RESET    ;
  21:J P[1:home] 30% FINE    ;
  22:  //J P[2] 100% FINE ;
/POS
P[1:"home"]{
   GP1:
   UF : 0, UT : 1,
   J1=     0.000 deg,   J2=     0.000 deg,   J3=     0.000 deg,
   J4=     0.000 deg,   J5=   -90.000 deg,   J6=     0.000 deg
};
P[2]{
   GP1:
   UF : 0, UT : 1,
   J1=    25.500 deg,   J2=    10.250 deg,   J3=   -15.000 deg,
   J4=     0.000 deg,   J5=   -75.125 deg,   J6=    12.000 deg
};
P[3]{
   GP1:
   UF : 0, UT : 1,
   J1=    30.000 deg,   J2=    15.000 deg,   J3=   -10.000 deg,
   J4=     5.000 deg,   J5=   -80.000 deg,   J6=    20.000 deg
};
/END
